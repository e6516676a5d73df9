//! Connecting and closing a client, and what it knows: the descriptor, the instrument and its
//! status.

use core::ffi::c_char;

use covrank_component::client::{Client, ClientConfig, Role, WaitMode};
use covrank_ipc_types as wire;

use crate::handle::{self, Kind};
use crate::marshal::{client, ms, put_req, text};
use crate::result::{Fail, covrank_result, guard};
use crate::types::{
    COVRANK_ROLE_CONTROL, COVRANK_ROLE_MONITOR, COVRANK_WAIT_SLEEP, COVRANK_WAIT_SPIN, covrank_client,
    covrank_client_status, covrank_connect_options,
};

/// Connects to the covrank service of instance `prefix` (waiting for it up to the connect
/// timeout) and writes the new client to `out`. A controlling host claims the instance
/// (`COVRANK_ERROR_CLAIMED` when another host holds it); a monitor only reads. `options` NULL
/// means the defaults. Errors: `COVRANK_ERROR_BAD_PREFIX`, `COVRANK_ERROR_NO_SERVICE`,
/// `COVRANK_ERROR_WIRE_MISMATCH`, `COVRANK_ERROR_CLAIMED`, `COVRANK_ERROR_TIMEOUT`, ...
///
/// Thread-safe; the client belongs to the calling thread (every call on it, its loans and its
/// views must come from this thread: others get `COVRANK_ERROR_WRONG_THREAD`).
///
/// # Safety
/// `prefix` is a NUL-terminated string; `options` is NULL or points to an initialised
/// `covrank_connect_options`; `out` is valid for a write (NULL is refused).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_connect(
    prefix: *const c_char,
    options: *const covrank_connect_options,
    out: *mut *mut covrank_client,
) -> covrank_result {
    guard(|| {
        if out.is_null() {
            return Err(Fail::null("out"));
        }
        // SAFETY: the caller's guarantee.
        let prefix = unsafe { text(prefix, "prefix") }?;
        let mut config = ClientConfig::new(prefix);
        if !options.is_null() {
            // SAFETY: non-null and initialised (the caller's guarantee); plain data, copied.
            let o = unsafe { options.read() };
            config.role = match o.role {
                COVRANK_ROLE_CONTROL => Role::Control,
                COVRANK_ROLE_MONITOR => Role::Monitor,
                r => {
                    return Err(Fail::arg(format!(
                        "role {r} is neither COVRANK_ROLE_CONTROL nor COVRANK_ROLE_MONITOR"
                    )));
                }
            };
            config.wait = match o.wait {
                COVRANK_WAIT_SLEEP => WaitMode::Sleep,
                COVRANK_WAIT_SPIN => WaitMode::Spin,
                w => return Err(Fail::arg(format!("wait {w} is neither COVRANK_WAIT_SLEEP nor COVRANK_WAIT_SPIN"))),
            };
            config.host_id = o.host_id;
            config.connect_timeout = ms(o.connect_timeout_ms);
            config.notify_service = o.notify_service != 0;
            config.handle_signals = o.handle_signals != 0;
        }
        let client = Client::connect(config)?;
        let h = handle::register(covrank_client { client, ranking: None, held: [false; 2] }, Kind::Client);
        // SAFETY: checked non-null above; valid for a write (the caller's guarantee).
        unsafe { out.write(h) };
        Ok(())
    })
}

/// Closes a client: a controlling host releases the instance; outstanding views end (their
/// pointers dangle). NULL is a no-op; a destroyed handle, or one of another thread, is left
/// alone (the refusal is the thread's last error detail).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` is NULL or a pointer returned by `covrank_client_connect` (checked before use).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_free(client: *mut covrank_client) {
    let _ = guard(|| handle::take(client, Kind::Client, "client").map(drop));
}

// ---------------------------------------------------------------------------------------------
// Descriptor and status

/// Copies the service's descriptor (versions, epoch, geometry, instrument catalogue, top-K,
/// buffer sizes, controller) as last received.
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `out` is valid for a write (NULL refused).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_descriptor(
    client: *mut covrank_client,
    out: *mut wire::Descriptor,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, false) }?;
        // SAFETY: the caller's guarantee.
        unsafe { put_req(out, *h.client.descriptor(), "out") }
    })
}

/// Looks the instrument called `name` up in the service's catalogue and writes its index to
/// `out` (`COVRANK_ERROR_UNKNOWN_INSTRUMENT` if there is none).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `name` is a NUL-terminated string; `out` is valid for a
/// write (NULL refused).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_instrument(
    client: *mut covrank_client,
    name: *const c_char,
    out: *mut u16,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, false) }?;
        // SAFETY: the caller's guarantee.
        let name = unsafe { text(name, "name") }?;
        if out.is_null() {
            return Err(Fail::null("out"));
        }
        let index = h.client.instrument(name)?;
        // SAFETY: the caller's guarantee.
        unsafe { put_req(out, index, "out") }
    })
}

/// Copies the client's status (host id, epoch, next sequence, missed rankings, role, whether the
/// epoch changed and whether the service was seen to die).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `out` is valid for a write (NULL refused).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_status(
    client: *mut covrank_client,
    out: *mut covrank_client_status,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, false) }?;
        let c = &h.client;
        let s = covrank_client_status {
            host_id: c.host_id(),
            epoch: c.epoch(),
            next_sequence: c.next_sequence(),
            rankings_missed: c.rankings_missed(),
            role: if c.role() == Role::Monitor { COVRANK_ROLE_MONITOR } else { COVRANK_ROLE_CONTROL },
            epoch_changed: u8::from(c.epoch_changed()),
            service_gone: u8::from(c.service_gone()),
            _pad: [0; 2],
        };
        // SAFETY: the caller's guarantee.
        unsafe { put_req(out, s, "out") }
    })
}
