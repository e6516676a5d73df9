//! Observation events and requests. These only send: the answer or ranking is waited for with
//! `covrank_client_call`, `covrank_client_wait_answer` or `covrank_client_wait_ranking`.

use covrank_component::client::{Client, ClientError, Observation};

use crate::marshal::{client, put};
use crate::result::{Fail, covrank_result, guard};
use crate::types::{covrank_client, covrank_observation};

/// Sends a new observation (state requested); writes the message's sequence number to
/// `sequence` (if not NULL). The service's verdict comes with `covrank_client_call`.
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `observation` points to an initialised
/// `covrank_observation` (NULL refused); `sequence` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_add(
    client: *mut covrank_client,
    observation: *const covrank_observation,
    sequence: *mut u64,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, true) }?;
        if observation.is_null() {
            return Err(Fail::null("observation"));
        }
        // SAFETY: non-null and initialised (the caller's guarantee); plain data, copied.
        let o = unsafe { observation.read() };
        let seq = h.client.add(&Observation {
            id: o.id,
            instrument: o.instrument,
            x: o.x,
            y: o.y,
            azimuth_deg: o.azimuth_deg,
            cost: o.cost,
        })?;
        // SAFETY: the caller's guarantee.
        unsafe { put(sequence, seq) };
        Ok(())
    })
}

/// The body of the events that name one observation.
///
/// # Safety
/// As the exported functions that call it.
unsafe fn id_event(
    client: *mut covrank_client,
    id: u32,
    sequence: *mut u64,
    send: fn(&mut Client, u32) -> Result<u64, ClientError>,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, true) }?;
        let seq = send(&mut h.client, id)?;
        // SAFETY: the caller's guarantee.
        unsafe { put(sequence, seq) };
        Ok(())
    })
}

/// Sends "schedule observation `id`" (requested -> pending). Writes the message's sequence number to `sequence` (if not NULL).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `sequence` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_schedule(
    client: *mut covrank_client,
    id: u32,
    sequence: *mut u64,
) -> covrank_result {
    // SAFETY: the caller's guarantees are this function's.
    unsafe { id_event(client, id, sequence, Client::schedule) }
}

/// Sends "unschedule observation `id`" (pending -> requested). Writes the message's sequence number to `sequence` (if not NULL).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `sequence` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_unschedule(
    client: *mut covrank_client,
    id: u32,
    sequence: *mut u64,
) -> covrank_result {
    // SAFETY: the caller's guarantees are this function's.
    unsafe { id_event(client, id, sequence, Client::unschedule) }
}

/// Sends "commit observation `id`" (pending -> committed). Writes the message's sequence number to `sequence` (if not NULL).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `sequence` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_commit(
    client: *mut covrank_client,
    id: u32,
    sequence: *mut u64,
) -> covrank_result {
    // SAFETY: the caller's guarantees are this function's.
    unsafe { id_event(client, id, sequence, Client::commit) }
}

/// Sends "observation `id` executed" (committed -> executed). Writes the message's sequence number to `sequence` (if not NULL).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `sequence` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_execute(
    client: *mut covrank_client,
    id: u32,
    sequence: *mut u64,
) -> covrank_result {
    // SAFETY: the caller's guarantees are this function's.
    unsafe { id_event(client, id, sequence, Client::execute) }
}

/// Sends "rescind observation `id`" (committed -> requested). Writes the message's sequence number to `sequence` (if not NULL).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `sequence` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_rescind(
    client: *mut covrank_client,
    id: u32,
    sequence: *mut u64,
) -> covrank_result {
    // SAFETY: the caller's guarantees are this function's.
    unsafe { id_event(client, id, sequence, Client::rescind) }
}

/// Sends "withdraw observation `id`" (any state but executed -> gone). Writes the message's sequence number to `sequence` (if not NULL).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `sequence` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_withdraw(
    client: *mut covrank_client,
    id: u32,
    sequence: *mut u64,
) -> covrank_result {
    // SAFETY: the caller's guarantees are this function's.
    unsafe { id_event(client, id, sequence, Client::withdraw) }
}

/// Sends a request of `kind` (`COVRANK_REQUEST_FULL_RANKING`, `_RESYNC`, `_DESCRIPTOR`,
/// `_RELEASE` of `covrank_ipc.h`; the service refuses unknown kinds); writes its sequence number
/// to `sequence` (if not NULL).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `sequence` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_request(
    client: *mut covrank_client,
    kind: u16,
    sequence: *mut u64,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, true) }?;
        let seq = h.client.send_request(kind)?;
        // SAFETY: the caller's guarantee.
        unsafe { put(sequence, seq) };
        Ok(())
    })
}
