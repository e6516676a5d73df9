//! Grids: loaned shared memory the host fills and sends, or a grid copied from host memory.

use crate::handle::{self, Kind};
use crate::marshal::{client, grid_kind, put, window};
use crate::result::{Fail, covrank_result, guard};
use crate::types::{covrank_client, covrank_grid_loan, covrank_window};

/// Loans shared memory for a grid (`kind` `COVRANK_GRID_TERRAIN` or `_PRIORITY`, `scope`
/// `COVRANK_GRID_FULL` or `_PATCH`) over `window` of the working grid: writes the loan to
/// `loan`, a pointer to its `window.rows * window.cols` row-major values (set to NaN) to
/// `values` and their number to `len`. Fill the values, then `covrank_grid_loan_send` (or
/// `covrank_grid_loan_discard`). One loan at a time per client; monitors cannot loan.
///
/// Call from the client's thread; the loan belongs to it too.
///
/// # Safety
/// `client` as in `covrank_client_free`; `window` points to an initialised `covrank_window`;
/// `loan`, `values` and `len` are valid for a write (NULL refused).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_loan_grid(
    client: *mut covrank_client,
    kind: u16,
    scope: u16,
    window: *const covrank_window,
    loan: *mut *mut covrank_grid_loan,
    values: *mut *mut f32,
    len: *mut usize,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, false) }?;
        if window.is_null() {
            return Err(Fail::null("window"));
        }
        if loan.is_null() || values.is_null() || len.is_null() {
            return Err(Fail::null(if loan.is_null() {
                "loan"
            } else if values.is_null() {
                "values"
            } else {
                "len"
            }));
        }
        let (k, s) = grid_kind(kind, scope)?;
        // SAFETY: non-null and initialised (the caller's guarantee); plain data, copied.
        let w = self::window(unsafe { &*window });
        let g = h.client.grid_loan(k, s, w)?;
        let p = handle::register(covrank_grid_loan { loan: g }, Kind::GridLoan);
        // SAFETY: just registered on this thread; no other reference exists yet.
        let l = unsafe { handle::get(p, Kind::GridLoan, "loan") }?;
        let v = l.loan.values_mut();
        // SAFETY: all three checked non-null; valid for writes (the caller's guarantee).
        unsafe {
            values.write(v.as_mut_ptr());
            len.write(v.len());
            loan.write(p);
        }
        Ok(())
    })
}

/// Sends a loaned grid; writes the message's sequence number to `sequence` (if not NULL). Once
/// both handles are valid the loan is consumed, whatever the result (its pointer dangles
/// afterwards); a NULL or invalid `client` or `loan` leaves it as it was. A loan of another
/// client is refused with `COVRANK_ERROR_BAD_GRID` (and discarded).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `loan` a pointer returned by `covrank_client_loan_grid`
/// (checked before use); `sequence` is NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_grid_loan_send(
    client: *mut covrank_client,
    loan: *mut covrank_grid_loan,
    sequence: *mut u64,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, false) }?;
        if loan.is_null() {
            return Err(Fail::null("loan"));
        }
        let l = handle::take(loan, Kind::GridLoan, "loan")?.ok_or_else(|| Fail::null("loan"))?;
        let seq = h.client.send_loan(l.loan)?;
        // SAFETY: the caller's guarantee.
        unsafe { put(sequence, seq) };
        Ok(())
    })
}

/// Discards a loaned grid (nothing is sent). NULL is a no-op; a destroyed loan, or one of
/// another thread, is left alone.
///
/// Call from the loan's thread.
///
/// # Safety
/// `loan` is NULL or a pointer returned by `covrank_client_loan_grid` (checked before use).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_grid_loan_discard(loan: *mut covrank_grid_loan) {
    let _ = guard(|| handle::take(loan, Kind::GridLoan, "loan").map(drop));
}

/// Sends `len` row-major values for the cells of `window` (copied once, straight into shared
/// memory); writes the message's sequence number to `sequence` (if not NULL).
///
/// Call from the client's thread.
///
/// # Safety
/// `client` as in `covrank_client_free`; `window` points to an initialised `covrank_window`;
/// `values` is valid for reads of `len` floats (NULL refused unless `len` is 0); `sequence` is
/// NULL or valid for a write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn covrank_client_send_grid(
    client: *mut covrank_client,
    kind: u16,
    scope: u16,
    window: *const covrank_window,
    values: *const f32,
    len: usize,
    sequence: *mut u64,
) -> covrank_result {
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, false) }?;
        if window.is_null() {
            return Err(Fail::null("window"));
        }
        let (k, s) = grid_kind(kind, scope)?;
        // SAFETY: non-null and initialised (the caller's guarantee); plain data, copied.
        let w = self::window(unsafe { &*window });
        let v: &[f32] = if len == 0 {
            &[]
        } else if values.is_null() {
            return Err(Fail::null("values"));
        } else {
            // SAFETY: non-null and valid for `len` reads (the caller's guarantee); only read
            // during this call.
            unsafe { core::slice::from_raw_parts(values, len) }
        };
        if v.len() != w.cells() {
            return Err(Fail::arg(format!("{} values for a window of {} cells", v.len(), w.cells())));
        }
        let seq = h.client.send_grid(k, s, w, v)?;
        // SAFETY: the caller's guarantee.
        unsafe { put(sequence, seq) };
        Ok(())
    })
}
