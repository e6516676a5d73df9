//! The helpers the exported functions share: optional and required out-parameters, string
//! arguments, the registry-checked client handle, windows and grid kinds, and how a ranking is
//! kept and a failed wait is reported.

use core::ffi::{CStr, c_char};
use std::sync::Arc;
use std::time::Duration;

use covrank_component::client::{ClientError, Ranking};
use covrank_ipc_types::{self as wire, GridKind, GridScope, Window};

use crate::handle::{self, Kind};
use crate::result::{Fail, covrank_result};
use crate::types::{covrank_client, covrank_window};

pub(crate) fn ms(timeout_ms: u32) -> Duration {
    Duration::from_millis(u64::from(timeout_ms))
}

/// Writes `v` to `out` unless `out` is NULL (optional out-parameters).
///
/// # Safety
/// `out` is NULL or valid for a write of `T`.
pub(crate) unsafe fn put<T>(out: *mut T, v: T) {
    if !out.is_null() {
        // SAFETY: non-null, and the caller guarantees it is valid for writes.
        unsafe { out.write(v) };
    }
}

/// Writes `v` to a required out-parameter.
///
/// # Safety
/// `out` is NULL (refused) or valid for a write of `T`.
pub(crate) unsafe fn put_req<T>(out: *mut T, v: T, what: &str) -> Result<(), Fail> {
    if out.is_null() {
        return Err(Fail::null(what));
    }
    // SAFETY: non-null, and the caller guarantees it is valid for writes.
    unsafe { out.write(v) };
    Ok(())
}

/// A UTF-8 string argument.
///
/// # Safety
/// `s` is NULL (refused) or a NUL-terminated string valid for reads.
pub(crate) unsafe fn text<'a>(s: *const c_char, what: &str) -> Result<&'a str, Fail> {
    if s.is_null() {
        return Err(Fail::null(what));
    }
    // SAFETY: non-null and NUL-terminated (the caller's guarantee).
    let c = unsafe { CStr::from_ptr(s) };
    c.to_str().map_err(|_| Fail::arg(format!("{what} is not UTF-8")))
}

/// The client behind a handle; with `receiving`, refused while a coverage view is held (the
/// call would update the memory the view points at).
///
/// # Safety
/// `c` is NULL, or a pointer that was returned by `covrank_client_connect` (checked against the
/// registry before use).
pub(crate) unsafe fn client<'a>(c: *mut covrank_client, receiving: bool) -> Result<&'a mut covrank_client, Fail> {
    // SAFETY: registry-checked; exported functions hold no other reference to the handle.
    let h = unsafe { handle::get(c, Kind::Client, "client") }?;
    if receiving && h.held.iter().any(|b| *b) {
        return Err(Fail::new(
            covrank_result::COVRANK_ERROR_VIEW_HELD,
            "a coverage view is acquired: call covrank_coverage_release first",
        ));
    }
    Ok(h)
}

pub(crate) fn window(w: &covrank_window) -> Window {
    Window { row0: w.row0, col0: w.col0, rows: w.rows, cols: w.cols }
}

pub(crate) fn grid_kind(kind: u16, scope: u16) -> Result<(GridKind, GridScope), Fail> {
    let k = GridKind::try_from(kind).map_err(|e| Fail::arg(e.to_string()))?;
    let s = GridScope::try_from(scope).map_err(|e| Fail::arg(e.to_string()))?;
    Ok((k, s))
}

/// Stores the ranking and copies its header out.
///
/// # Safety
/// `out` is NULL or valid for a write.
pub(crate) unsafe fn keep(h: &mut covrank_client, r: Arc<Ranking>, out: *mut wire::RankingHeader) {
    // SAFETY: the caller's guarantee.
    unsafe { put(out, r.header) };
    h.ranking = Some(r);
}

/// The failure of a wait. A timeout while the service is dead becomes
/// `COVRANK_ERROR_SERVICE_GONE`: iceoryx2 reports a dead node's notifier only once someone cleans
/// the dead node up, so a timed-out wait runs the cleanup and takes in the event it raises.
pub(crate) fn waited(h: &mut covrank_client, e: ClientError) -> Fail {
    if matches!(e, ClientError::Timeout(..)) && !h.client.service_gone() {
        h.client.cleanup_dead_nodes();
        let after = Some((h.client.epoch(), u64::MAX));
        let _ = h.client.next_ranking(after, Duration::from_millis(20));
    }
    if h.client.service_gone() && matches!(e, ClientError::Timeout(..) | ClientError::ServiceGone) {
        return Fail::new(
            covrank_result::COVRANK_ERROR_SERVICE_GONE,
            format!("{e}; the service is gone (its notifier died): restart it, then resync"),
        );
    }
    Fail::from(e)
}
