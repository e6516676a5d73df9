//! The registry of live handles. A handle is a `Box` leaked to C; its address is registered with
//! its kind and the thread that created it. Every call looks the address up *before* touching
//! the memory behind it, so NULL, a destroyed handle (removed by its `_free`), a pointer of
//! another kind and a handle from another thread are refused with a code and never
//! dereferenced. (A magic number in the handle would have to be read from freed memory to
//! detect a use after free; the registry never reads it.)
//!
//! Limit: an address freed and then reused by a new handle of the same kind on the same thread
//! is that new handle; C cannot tell the two apart either.

use std::collections::HashMap;
use std::sync::{LazyLock, Mutex, PoisonError};
use std::thread::ThreadId;

use crate::result::{Fail, covrank_result};

/// What a registered address is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Client,
    GridLoan,
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    kind: Kind,
    thread: ThreadId,
}

static LIVE: LazyLock<Mutex<HashMap<usize, Entry>>> = LazyLock::new(|| Mutex::new(HashMap::new()));

fn live() -> std::sync::MutexGuard<'static, HashMap<usize, Entry>> {
    LIVE.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Leaks `value` to C as a registered handle of `kind`, owned by the calling thread.
pub(crate) fn register<T>(value: T, kind: Kind) -> *mut T {
    let p = Box::into_raw(Box::new(value));
    live().insert(p as usize, Entry { kind, thread: std::thread::current().id() });
    p
}

fn check(map: &HashMap<usize, Entry>, addr: usize, kind: Kind, what: &str) -> Result<(), Fail> {
    match map.get(&addr) {
        Some(e) if e.kind == kind && e.thread == std::thread::current().id() => Ok(()),
        Some(e) if e.kind == kind => Err(Fail::new(
            covrank_result::COVRANK_ERROR_WRONG_THREAD,
            format!(
                "{what} {addr:#x} was created on thread {:?}, called from {:?}",
                e.thread,
                std::thread::current().id()
            ),
        )),
        _ => Err(Fail::new(
            covrank_result::COVRANK_ERROR_INVALID_HANDLE,
            format!("{what} {addr:#x} is not a live {what} (destroyed, or never created)"),
        )),
    }
}

/// The handle behind `p`, if `p` is a live handle of `kind` owned by this thread.
///
/// # Safety
/// No other reference to the handle may be alive for `'a`. Handles are used by their own thread
/// only (checked here) and no exported function keeps a reference past its return, so each call
/// holds the only one.
pub(crate) unsafe fn get<'a, T>(p: *mut T, kind: Kind, what: &str) -> Result<&'a mut T, Fail> {
    if p.is_null() {
        return Err(Fail::null(what));
    }
    check(&live(), p as usize, kind, what)?;
    // SAFETY: `p` is registered, so it came from `register::<T>` (the kind pins the type) and
    // has not been freed (`take` unregisters before freeing); it is used on its own thread, and
    // the caller guarantees no other reference exists.
    Ok(unsafe { &mut *p })
}

/// Unregisters the handle behind `p` and hands its ownership back. `Ok(None)` for NULL (a
/// `_free(NULL)` is a no-op).
pub(crate) fn take<T>(p: *mut T, kind: Kind, what: &str) -> Result<Option<Box<T>>, Fail> {
    if p.is_null() {
        return Ok(None);
    }
    {
        let mut map = live();
        check(&map, p as usize, kind, what)?;
        map.remove(&(p as usize));
    }
    // SAFETY: `p` was registered by `register::<T>` (same kind, so same type), on this thread,
    // and is now unregistered, so no later call can reach it: this is the only owner.
    Ok(Some(unsafe { Box::from_raw(p) }))
}

/// Whether `p` is a live handle of `kind` (any thread).
pub(crate) fn is_live<T>(p: *const T, kind: Kind) -> bool {
    live().get(&(p as usize)).is_some_and(|e| e.kind == kind)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn freed_and_foreign_handles_are_refused() {
        let p = register(5u32, Kind::Client);
        // SAFETY: the only reference.
        assert_eq!(unsafe { get(p, Kind::Client, "client") }.map(|v| *v).ok(), Some(5));
        // SAFETY: refused before any dereference.
        let wrong_kind = unsafe { get(p, Kind::GridLoan, "loan") };
        assert_eq!(wrong_kind.err().map(|f| f.code), Some(covrank_result::COVRANK_ERROR_INVALID_HANDLE));
        let addr = p as usize;
        let other = std::thread::spawn(move || {
            // SAFETY: refused before any dereference (another thread).
            unsafe { get(addr as *mut u32, Kind::Client, "client") }.err().map(|f| f.code)
        })
        .join()
        .ok()
        .flatten();
        assert_eq!(other, Some(covrank_result::COVRANK_ERROR_WRONG_THREAD));
        assert!(take(p, Kind::Client, "client").ok().flatten().is_some());
        // SAFETY: refused before any dereference (freed).
        let freed = unsafe { get(p, Kind::Client, "client") };
        assert_eq!(freed.err().map(|f| f.code), Some(covrank_result::COVRANK_ERROR_INVALID_HANDLE));
        assert_eq!(
            take(p, Kind::Client, "client").err().map(|f| f.code),
            Some(covrank_result::COVRANK_ERROR_INVALID_HANDLE)
        );
        assert!(take(core::ptr::null_mut::<u32>(), Kind::Client, "client").ok().is_some_and(|v| v.is_none()));
    }
}
