//! Coverage views: waiting for coverage updates and read-only views of the client's copy of a
//! coverage matrix.

use covrank_ipc_types::Matrix;

use crate::handle::{self, Kind};
use crate::marshal::{client, ms, waited};
use crate::result::{Fail, covrank_result, guard, guard_value};
use crate::types::{covrank_client, covrank_coverage_view};

/// Waits up to `timeout_ms` until the host's views of E and P belong to the kept ranking (or a
/// later one). `COVRANK_ERROR_NO_DATA` before the first ranking.
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_wait_coverage(client: *mut covrank_client, timeout_ms: u32) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, true) }?;
        let header = h.ranking.as_ref().map(|r| r.header).ok_or_else(|| {
            Fail::new(covrank_result::COVRANK_ERROR_NO_DATA, "no ranking received yet (wait for one first)")
        })?;
        h.client.wait_coverage(&header, ms(timeout_ms)).map_err(|e| waited(h, e))
    })
}

/// Acquires a read-only view of the host's copy of a coverage matrix (`matrix`
/// `COVRANK_MATRIX_EXECUTED` or `COVRANK_MATRIX_PENDING`) without copying it: `out` gets the
/// header and a pointer to the values. Until `covrank_coverage_release`, calls that receive
/// (sends and waits) are refused with `COVRANK_ERROR_VIEW_HELD`, so the values cannot change
/// under the reader. The first acquire takes in what arrived; while one view is held, acquiring
/// the other reads without receiving. `COVRANK_ERROR_NO_DATA` before the first full grid.
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `out` is valid for a write (NULL refused).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_coverage_acquire(
    client: *mut covrank_client,
    matrix: u16,
    out: *mut covrank_coverage_view,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, false) }?;
        if out.is_null() {
            return Err(Fail::null("out"));
        }
        let m = Matrix::try_from(matrix).map_err(|e| Fail::arg(e.to_string()))?;
        let i = usize::from(m == Matrix::Pending);
        if h.held[i] {
            return Err(Fail::new(covrank_result::COVRANK_ERROR_VIEW_HELD, format!("{m} is acquired already")));
        }
        if !h.held.iter().any(|b| *b) {
            h.client.latest_ranking()?;
        }
        let view = h.client.coverage_view(m).ok_or_else(|| {
            Fail::new(covrank_result::COVRANK_ERROR_NO_DATA, format!("no full {m} grid received yet"))
        })?;
        let v =
            covrank_coverage_view { header: *view.header(), values: view.values().as_ptr(), len: view.values().len() };
        // SAFETY: checked non-null; valid for a write (the caller's guarantee).
        unsafe { out.write(v) };
        h.held[i] = true;
        Ok(())
    })
}

/// Releases a view acquired by `covrank_coverage_acquire` (its pointer dangles afterwards).
/// Releasing a matrix that is not acquired is `COVRANK_ERROR_INVALID_ARGUMENT`.
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_coverage_release(client: *mut covrank_client, matrix: u16) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, false) }?;
        let m = Matrix::try_from(matrix).map_err(|e| Fail::arg(e.to_string()))?;
        let i = usize::from(m == Matrix::Pending);
        if !h.held[i] {
            return Err(Fail::arg(format!("{m} is not acquired")));
        }
        h.held[i] = false;
        Ok(())
    })
}

/// Whether `client` is a live client handle (of any thread). For diagnostics only: a handle
/// may be freed right after.
///
/// Thread-safe.
#[unsafe(no_mangle)]
pub extern "C" fn covrank_client_is_live(client: *const covrank_client) -> u8 {
    guard_value(0, || u8::from(handle::is_live(client, Kind::Client)))
}
