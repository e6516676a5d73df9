//! The library functions, which need no client: versions, result messages, the calling
//! thread's last error detail and the default connect options. All are thread-safe.

use core::ffi::c_char;

use covrank_ipc_types as wire;

use crate::marshal::{put, put_req};
use crate::result::{covrank_result, guard, guard_value, message_ptr, with_last_error};
use crate::types::{COVRANK_ROLE_CONTROL, COVRANK_WAIT_SLEEP, covrank_connect_options};

/// The version of libcovrank (the crate version), a static NUL-terminated string.
///
/// Thread-safe.
#[unsafe(no_mangle)]
pub extern "C" fn covrank_version() -> *const c_char {
    guard_value(c"?".as_ptr(), || {
        static VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), "\0");
        VERSION.as_ptr().cast()
    })
}

/// The wire contract version this library speaks (`COVRANK_WIRE_VERSION` of `covrank_ipc.h`).
///
/// Thread-safe.
#[unsafe(no_mangle)]
pub extern "C" fn covrank_wire_version() -> u32 {
    guard_value(0, || wire::WIRE_VERSION)
}

/// The static, NUL-terminated message of a result code (never NULL; an integer that is no
/// covrank result gets a message saying so).
///
/// Thread-safe.
#[unsafe(no_mangle)]
pub extern "C" fn covrank_result_message(result: u32) -> *const c_char {
    guard_value(c"?".as_ptr(), || message_ptr(result))
}

/// Copies the detail of the calling thread's last failed call (empty after a success) into
/// `buf` as a NUL-terminated string and writes its length including the NUL to `needed` (if not
/// NULL). A `buf` of `cap` bytes too short for it gets `COVRANK_ERROR_INSUFFICIENT_SIZE` and
/// nothing; `buf` may be NULL when `cap` is 0, to ask for the length. This call keeps the detail.
///
/// Thread-safe (the detail is per thread).
///
/// # Safety
/// `buf` is NULL or valid for writes of `cap` bytes; `needed` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_last_error_detail(buf: *mut c_char, cap: usize, needed: *mut usize) -> covrank_result {
    guard_value(covrank_result::COVRANK_ERROR_PANIC, || {
        with_last_error(|s| {
            let n = s.len() + 1;
            // SAFETY: the caller's guarantee.
            unsafe { put(needed, n) };
            if cap < n {
                return covrank_result::COVRANK_ERROR_INSUFFICIENT_SIZE;
            }
            if buf.is_null() {
                return covrank_result::COVRANK_ERROR_NULL_PARAMETER;
            }
            // SAFETY: `buf` holds `cap >= n` bytes (the caller's guarantee); the source is a
            // live `str` of `n - 1` bytes that cannot overlap caller memory.
            unsafe {
                core::ptr::copy_nonoverlapping(s.as_ptr(), buf.cast::<u8>(), n - 1);
                buf.add(n - 1).write(0);
            }
            covrank_result::COVRANK_RESULT_OK
        })
    })
}

/// Fills `options` with the defaults: controlling host, fresh host id, sleep, 10 s connect
/// timeout, notify the service, signals left to the host.
///
/// Thread-safe.
///
/// # Safety
/// `options` is NULL (refused) or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_connect_options_init(options: *mut covrank_connect_options) -> covrank_result {
    guard(|| {
        let o = covrank_connect_options {
            role: COVRANK_ROLE_CONTROL,
            wait: COVRANK_WAIT_SLEEP,
            host_id: 0,
            connect_timeout_ms: 10_000,
            notify_service: 1,
            handle_signals: 0,
            _pad: [0; 2],
        };
        // SAFETY: the caller's guarantee.
        unsafe { put_req(options, o, "options") }
    })
}
