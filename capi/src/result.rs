//! The one result enum of the C ABI, its static messages, the per-thread detail of the last
//! failure, and the panic boundary every exported function runs inside.

use core::ffi::c_char;
use std::cell::RefCell;
use std::panic::{AssertUnwindSafe, catch_unwind};

use covrank_component::client::ClientError;
use covrank_component::transport::TransportError;

/// What a covrank call did. `COVRANK_RESULT_OK` is 0; every failure has a value in covrank's own range
/// `0x436F7601 ..= 0x436F76FF` ("Cov" + a byte), so it cannot be mistaken for an errno or
/// another library's code. `covrank_result_message` names each; `covrank_last_error_detail`
/// gives the detail of the calling thread's last failure.
#[allow(non_camel_case_types)]
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum covrank_result {
    /// success (0, the value of the wire's `COVRANK_OK` answer code too)
    COVRANK_RESULT_OK = 0,
    /// a required pointer argument was NULL
    COVRANK_ERROR_NULL_PARAMETER = 0x436F_7601,
    /// the handle is not a live handle of this kind (destroyed, or never created)
    COVRANK_ERROR_INVALID_HANDLE = 0x436F_7602,
    /// the handle belongs to another thread (a client and its loans stay on the thread that connected)
    COVRANK_ERROR_WRONG_THREAD = 0x436F_7603,
    /// the caller's buffer is too short; the needed length was written to the length out-parameter
    COVRANK_ERROR_INSUFFICIENT_SIZE = 0x436F_7604,
    /// an argument is out of range (unknown code, string not UTF-8, window outside the grid, ...)
    COVRANK_ERROR_INVALID_ARGUMENT = 0x436F_7605,
    /// a coverage view is acquired: release it before calls that receive
    COVRANK_ERROR_VIEW_HELD = 0x436F_7606,
    /// nothing to read yet (no ranking received, no coverage grid received)
    COVRANK_ERROR_NO_DATA = 0x436F_7607,
    /// the instance prefix is not a valid name
    COVRANK_ERROR_BAD_PREFIX = 0x436F_7608,
    /// no covrank service serves this prefix (within the connect timeout)
    COVRANK_ERROR_NO_SERVICE = 0x436F_7609,
    /// the service speaks another wire version
    COVRANK_ERROR_WIRE_MISMATCH = 0x436F_760A,
    /// an iceoryx2 call failed
    COVRANK_ERROR_TRANSPORT = 0x436F_760B,
    /// nothing arrived within the timeout
    COVRANK_ERROR_TIMEOUT = 0x436F_760C,
    /// the message was not delivered (no service connected, or its buffer is full)
    COVRANK_ERROR_NOT_DELIVERED = 0x436F_760D,
    /// the answer was overwritten before it was read
    COVRANK_ERROR_ANSWER_LOST = 0x436F_760E,
    /// the grid does not fit the working grid, or the loan is another client's
    COVRANK_ERROR_BAD_GRID = 0x436F_760F,
    /// the service died (its notifier is gone) and nothing arrived in time
    COVRANK_ERROR_SERVICE_GONE = 0x436F_7610,
    /// another host controls the instance
    COVRANK_ERROR_CLAIMED = 0x436F_7611,
    /// the service refused the message: the answer carries its error code and field
    COVRANK_ERROR_REFUSED = 0x436F_7612,
    /// the sequence counter is exhausted (reconnect)
    COVRANK_ERROR_SEQUENCE_EXHAUSTED = 0x436F_7613,
    /// a monitor cannot send
    COVRANK_ERROR_READ_ONLY = 0x436F_7614,
    /// the service's catalogue has no instrument of this name
    COVRANK_ERROR_UNKNOWN_INSTRUMENT = 0x436F_7615,
    /// a panic inside covrank was caught at the boundary (a bug: please report it)
    COVRANK_ERROR_PANIC = 0x436F_76FF,
}

use covrank_result::*;

impl covrank_result {
    /// Every value, in code order.
    const ALL: [covrank_result; 23] = [
        COVRANK_RESULT_OK,
        COVRANK_ERROR_NULL_PARAMETER,
        COVRANK_ERROR_INVALID_HANDLE,
        COVRANK_ERROR_WRONG_THREAD,
        COVRANK_ERROR_INSUFFICIENT_SIZE,
        COVRANK_ERROR_INVALID_ARGUMENT,
        COVRANK_ERROR_VIEW_HELD,
        COVRANK_ERROR_NO_DATA,
        COVRANK_ERROR_BAD_PREFIX,
        COVRANK_ERROR_NO_SERVICE,
        COVRANK_ERROR_WIRE_MISMATCH,
        COVRANK_ERROR_TRANSPORT,
        COVRANK_ERROR_TIMEOUT,
        COVRANK_ERROR_NOT_DELIVERED,
        COVRANK_ERROR_ANSWER_LOST,
        COVRANK_ERROR_BAD_GRID,
        COVRANK_ERROR_SERVICE_GONE,
        COVRANK_ERROR_CLAIMED,
        COVRANK_ERROR_REFUSED,
        COVRANK_ERROR_SEQUENCE_EXHAUSTED,
        COVRANK_ERROR_READ_ONLY,
        COVRANK_ERROR_UNKNOWN_INSTRUMENT,
        COVRANK_ERROR_PANIC,
    ];

    /// The static, NUL-terminated message of a code.
    pub const fn message(self) -> &'static core::ffi::CStr {
        match self {
            COVRANK_RESULT_OK => c"ok",
            COVRANK_ERROR_NULL_PARAMETER => c"a required pointer argument was NULL",
            COVRANK_ERROR_INVALID_HANDLE => c"not a live covrank handle of this kind (destroyed or never created)",
            COVRANK_ERROR_WRONG_THREAD => c"the handle belongs to another thread",
            COVRANK_ERROR_INSUFFICIENT_SIZE => c"the buffer is too short (the needed length was written)",
            COVRANK_ERROR_INVALID_ARGUMENT => c"an argument is out of range",
            COVRANK_ERROR_VIEW_HELD => c"a coverage view is acquired: release it first",
            COVRANK_ERROR_NO_DATA => c"nothing received yet",
            COVRANK_ERROR_BAD_PREFIX => c"the instance prefix is not a valid name",
            COVRANK_ERROR_NO_SERVICE => c"no covrank service serves this prefix",
            COVRANK_ERROR_WIRE_MISMATCH => c"the service speaks another wire version",
            COVRANK_ERROR_TRANSPORT => c"an iceoryx2 call failed",
            COVRANK_ERROR_TIMEOUT => c"timed out",
            COVRANK_ERROR_NOT_DELIVERED => c"the message was not delivered",
            COVRANK_ERROR_ANSWER_LOST => c"the answer was lost (overwritten before it was read)",
            COVRANK_ERROR_BAD_GRID => c"the grid does not fit the working grid (or the loan is another client's)",
            COVRANK_ERROR_SERVICE_GONE => c"the service is gone",
            COVRANK_ERROR_CLAIMED => c"another host controls the instance",
            COVRANK_ERROR_REFUSED => c"the service refused the message (see the answer's code and field)",
            COVRANK_ERROR_SEQUENCE_EXHAUSTED => c"the sequence counter is exhausted",
            COVRANK_ERROR_READ_ONLY => c"a monitor cannot send",
            COVRANK_ERROR_UNKNOWN_INSTRUMENT => c"the service has no instrument of this name",
            COVRANK_ERROR_PANIC => c"internal error: a panic was caught at the C boundary",
        }
    }

    /// The code of an integer, if it is one.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|r| *r as u32 == code)
    }
}

/// A failed call: its code and a detail for `covrank_last_error_detail`.
#[derive(Debug)]
pub(crate) struct Fail {
    pub(crate) code: covrank_result,
    pub(crate) detail: String,
}

impl Fail {
    pub(crate) fn new(code: covrank_result, detail: impl Into<String>) -> Self {
        Self { code, detail: detail.into() }
    }

    pub(crate) fn null(what: &str) -> Self {
        Self::new(COVRANK_ERROR_NULL_PARAMETER, format!("{what} is NULL"))
    }

    pub(crate) fn arg(detail: impl Into<String>) -> Self {
        Self::new(COVRANK_ERROR_INVALID_ARGUMENT, detail)
    }
}

impl From<ClientError> for Fail {
    fn from(e: ClientError) -> Self {
        let code = match &e {
            ClientError::Transport(TransportError::Instance(_)) => COVRANK_ERROR_BAD_PREFIX,
            ClientError::Transport(TransportError::NoService { .. }) => COVRANK_ERROR_NO_SERVICE,
            ClientError::Transport(TransportError::WireMismatch { .. }) => COVRANK_ERROR_WIRE_MISMATCH,
            ClientError::Transport(_) => COVRANK_ERROR_TRANSPORT,
            ClientError::Timeout(..) => COVRANK_ERROR_TIMEOUT,
            ClientError::NotDelivered { .. } => COVRANK_ERROR_NOT_DELIVERED,
            ClientError::AnswerLost(_) => COVRANK_ERROR_ANSWER_LOST,
            ClientError::BadGrid { .. } => COVRANK_ERROR_BAD_GRID,
            ClientError::ServiceGone => COVRANK_ERROR_SERVICE_GONE,
            ClientError::Claimed { .. } => COVRANK_ERROR_CLAIMED,
            ClientError::Refused { .. } => COVRANK_ERROR_REFUSED,
            ClientError::SequenceExhausted => COVRANK_ERROR_SEQUENCE_EXHAUSTED,
            ClientError::ReadOnly => COVRANK_ERROR_READ_ONLY,
            ClientError::UnknownInstrument(_) => COVRANK_ERROR_UNKNOWN_INSTRUMENT,
            _ => COVRANK_ERROR_TRANSPORT,
        };
        Self::new(code, e.to_string())
    }
}

thread_local! {
    /// The detail of this thread's last failed call ("" after a success).
    static LAST_ERROR: RefCell<String> = const { RefCell::new(String::new()) };
}

fn set_last_error(detail: &str) {
    LAST_ERROR.with(|l| {
        if let Ok(mut s) = l.try_borrow_mut() {
            s.clear();
            s.push_str(detail);
        }
    });
}

/// Calls `f` with this thread's last error detail.
pub(crate) fn with_last_error<R>(f: impl FnOnce(&str) -> R) -> R {
    LAST_ERROR.with(|l| match l.try_borrow() {
        Ok(s) => f(&s),
        Err(_) => f(""),
    })
}

/// The panic message of a caught panic.
fn panic_text(p: &(dyn core::any::Any + Send)) -> &str {
    p.downcast_ref::<&str>().copied().or_else(|| p.downcast_ref::<String>().map(String::as_str)).unwrap_or("?")
}

/// The panic boundary: the one place that catches a panic. Runs `f`; after a panic, records
/// its message as this thread's detail and returns `fallback`. Nothing unwinds into C.
pub(crate) fn guard_value<T>(fallback: T, f: impl FnOnce() -> T) -> T {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|p| {
        let detail = format!("panic caught at the C boundary: {}", panic_text(p.as_ref()));
        tracing::error!("{detail}");
        set_last_error(&detail);
        fallback
    })
}

/// [`guard_value`] for the functions that return a result: records the detail of a failure (or
/// clears it on success); a panic is `COVRANK_ERROR_PANIC`.
pub(crate) fn guard(f: impl FnOnce() -> Result<(), Fail>) -> covrank_result {
    guard_value(COVRANK_ERROR_PANIC, || match f() {
        Ok(()) => {
            set_last_error("");
            COVRANK_RESULT_OK
        }
        Err(fail) => {
            tracing::debug!(code = ?fail.code, detail = %fail.detail, "covrank C call failed");
            set_last_error(&fail.detail);
            fail.code
        }
    })
}

/// A pointer to the static message of a code (an unknown integer gets a message saying so).
pub(crate) fn message_ptr(code: u32) -> *const c_char {
    match covrank_result::from_code(code) {
        Some(r) => r.message().as_ptr(),
        None => c"not a covrank result code".as_ptr(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_distinct_and_in_range() {
        let mut seen = std::collections::HashSet::new();
        for r in covrank_result::ALL {
            assert!(seen.insert(r as u32));
            assert!(r == COVRANK_RESULT_OK || (0x436F_7601..=0x436F_76FF).contains(&(r as u32)), "{r:?}");
            assert_eq!(covrank_result::from_code(r as u32), Some(r));
            assert!(!r.message().is_empty());
        }
        assert_eq!(covrank_result::from_code(7), None);
    }

    #[test]
    fn a_panic_becomes_a_code_and_a_detail() {
        let r = guard(|| panic!("boom"));
        assert_eq!(r, COVRANK_ERROR_PANIC);
        with_last_error(|s| assert!(s.contains("boom"), "{s}"));
        assert_eq!(guard(|| Ok(())), COVRANK_RESULT_OK);
        with_last_error(|s| assert_eq!(s, ""));
        assert_eq!(guard_value(3, || panic!("value")), 3);
        with_last_error(|s| assert!(s.contains("value"), "{s}"));
    }

    #[test]
    fn a_failure_keeps_its_detail() {
        let r = guard(|| Err(Fail::arg("bad kind 9")));
        assert_eq!(r, COVRANK_ERROR_INVALID_ARGUMENT);
        with_last_error(|s| assert_eq!(s, "bad kind 9"));
    }
}
