//! Waiting for answers and rankings, the full ranking, resync, releasing the instance, and the
//! entries of the kept ranking.

use covrank_component::client::{Client, ClientError, Ranking};
use covrank_ipc_types as wire;
use std::sync::Arc;

use crate::marshal::{client, keep, ms, put, waited};
use crate::result::{Fail, covrank_result, guard};
use crate::types::{COVRANK_LIST_PENDING, COVRANK_LIST_REQUESTED, covrank_client};

/// Waits up to `timeout_ms` for this host's answer to message `sequence` and copies it to
/// `answer` (if not NULL). An answer that refuses the message gives `COVRANK_ERROR_REFUSED`
/// (the answer's `code`, `field` and `field_name` say why; the detail names them too).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `answer` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_wait_answer(
    client: *mut covrank_client,
    sequence: u64,
    timeout_ms: u32,
    answer: *mut wire::Answer,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, true) }?;
        let a = h.client.wait_answer(sequence, ms(timeout_ms)).map_err(|e| waited(h, e))?;
        // SAFETY: the caller's guarantee.
        unsafe { put(answer, a) };
        Client::accepted(&a)?;
        Ok(())
    })
}

/// Waits up to `timeout_ms` for a ranking that reflects message `sequence` (with `full` != 0,
/// only a full ranking counts; a monitor takes any ranking with `last_sequence >= sequence`).
/// The ranking is kept in the client (`covrank_client_ranking_entries` reads its lists) and its
/// header copied to `header` (if not NULL).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `header` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_wait_ranking(
    client: *mut covrank_client,
    sequence: u64,
    full: u8,
    timeout_ms: u32,
    header: *mut wire::RankingHeader,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, true) }?;
        let r = h.client.wait_ranking(sequence, full != 0, ms(timeout_ms)).map_err(|e| waited(h, e))?;
        // SAFETY: the caller's guarantee.
        unsafe { keep(h, r, header) };
        Ok(())
    })
}

/// The round trip of a sent message: waits for its answer (`COVRANK_ERROR_REFUSED` with the
/// answer when refused) and then for the ranking after it, each up to `timeout_ms`. Copies the
/// answer to `answer` and the ranking's header to `header` (each if not NULL); the ranking is
/// kept in the client.
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `answer` and `header` are NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_call(
    client: *mut covrank_client,
    sequence: u64,
    timeout_ms: u32,
    answer: *mut wire::Answer,
    header: *mut wire::RankingHeader,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, true) }?;
        let t = ms(timeout_ms);
        let a = h.client.wait_answer(sequence, t).map_err(|e| waited(h, e))?;
        // SAFETY: the caller's guarantee.
        unsafe { put(answer, a) };
        Client::accepted(&a)?;
        let r = h.client.wait_ranking(sequence, false, t).map_err(|e| waited(h, e))?;
        // SAFETY: the caller's guarantee.
        unsafe { keep(h, r, header) };
        Ok(())
    })
}

/// Requests the full ranking and waits for it (kept in the client; header copied to `header`
/// if not NULL).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `header` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_full_ranking(
    client: *mut covrank_client,
    timeout_ms: u32,
    header: *mut wire::RankingHeader,
) -> covrank_result {
    // SAFETY: the caller's guarantee (this function's `# Safety`).
    unsafe { keep_ranking(client, timeout_ms, header, Client::full_ranking) }
}

/// Resynchronises after a new epoch (claims the instance again, new sequence baseline, full
/// ranking, fresh coverage); the full ranking is kept and its header copied to `header` (if not
/// NULL).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `header` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_resync(
    client: *mut covrank_client,
    timeout_ms: u32,
    header: *mut wire::RankingHeader,
) -> covrank_result {
    // SAFETY: the caller's guarantee (this function's `# Safety`).
    unsafe { keep_ranking(client, timeout_ms, header, Client::resync) }
}

/// Gives up control of the instance (another host may claim it) and waits for the answer.
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_release(client: *mut covrank_client, timeout_ms: u32) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, true) }?;
        h.client.release(ms(timeout_ms)).map_err(|e| waited(h, e))
    })
}

/// Copies a list of the kept ranking (`COVRANK_LIST_REQUESTED`: highest contribution first;
/// `COVRANK_LIST_PENDING`: lowest first) into `entries` and writes the list's length to `count`.
/// When `capacity` is below the length: `COVRANK_ERROR_INSUFFICIENT_SIZE`, nothing copied, the
/// needed length in `count` (`entries` may be NULL with `capacity` 0 to ask for it).
/// `COVRANK_ERROR_NO_DATA` before the first ranking.
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `entries` is NULL or valid for writes of `capacity`
/// entries; `count` is valid for a write (NULL refused).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_ranking_entries(
    client: *mut covrank_client,
    list: u32,
    entries: *mut wire::RankEntry,
    capacity: usize,
    count: *mut usize,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, false) }?;
        if count.is_null() {
            return Err(Fail::null("count"));
        }
        let r = h.ranking.as_ref().ok_or_else(|| {
            Fail::new(covrank_result::COVRANK_ERROR_NO_DATA, "no ranking received yet (wait for one first)")
        })?;
        let src = match list {
            COVRANK_LIST_REQUESTED => &r.requested,
            COVRANK_LIST_PENDING => &r.pending,
            l => return Err(Fail::arg(format!("list {l} is neither COVRANK_LIST_REQUESTED nor COVRANK_LIST_PENDING"))),
        };
        // SAFETY: checked non-null; the caller's guarantee.
        unsafe { count.write(src.len()) };
        if capacity < src.len() {
            return Err(Fail::new(
                covrank_result::COVRANK_ERROR_INSUFFICIENT_SIZE,
                format!("{} entries do not fit in a buffer of {capacity}", src.len()),
            ));
        }
        if src.is_empty() {
            return Ok(());
        }
        if entries.is_null() {
            return Err(Fail::null("entries"));
        }
        // SAFETY: `entries` holds `capacity >= src.len()` entries (the caller's guarantee); the
        // source is the client's own Vec, which cannot overlap caller memory.
        unsafe { core::ptr::copy_nonoverlapping(src.as_ptr(), entries, src.len()) };
        Ok(())
    })
}

/// Runs `wait` (a call that ends in a full ranking) on the registry-checked `client`, keeps the
/// ranking and copies its header to `header` (if not NULL).
///
/// # Safety
/// `client` as in `covrank_client_free`; `header` is NULL or valid for a write.
unsafe fn keep_ranking(
    client: *mut covrank_client,
    timeout_ms: u32,
    header: *mut wire::RankingHeader,
    wait: fn(&mut Client, std::time::Duration) -> Result<Arc<Ranking>, ClientError>,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, true) }?;
        let r = wait(&mut h.client, ms(timeout_ms)).map_err(|e| waited(h, e))?;
        // SAFETY: the caller's guarantee.
        unsafe { keep(h, r, header) };
        Ok(())
    })
}
