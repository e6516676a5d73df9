//! The exported functions: the library, the client handle, grid loans and coverage views.
//!
//! Every function returns a [`covrank_result`] unless it is a `_free`/`_discard` (void) or a
//! pure lookup; every body runs inside [`guard`]; pointer arguments are checked for NULL and
//! handles against the registry before use.

use core::ffi::{CStr, c_char};
use std::time::Duration;

use covrank_component::client::{Client, ClientConfig, ClientError, GridLoan, Observation, Ranking, Role, WaitMode};
use covrank_ipc_types::{self as wire, GridKind, GridScope, Matrix, Window};

use crate::handle::{self, Kind};
use crate::result::{Fail, covrank_result, guard, guard_value, message_ptr, with_last_error};

/// [`covrank_connect_options::role`]: claims the instance (sends events, grids and requests).
pub const COVRANK_ROLE_CONTROL: u32 = 0;
/// [`covrank_connect_options::role`]: a read-only monitor.
pub const COVRANK_ROLE_MONITOR: u32 = 1;
/// [`covrank_connect_options::wait`]: block on the service's wake-up event (the default).
pub const COVRANK_WAIT_SLEEP: u32 = 0;
/// [`covrank_connect_options::wait`]: busy-poll (lowest latency; burns a core).
pub const COVRANK_WAIT_SPIN: u32 = 1;
/// `covrank_client_ranking_entries`: the requested observations, highest contribution first.
pub const COVRANK_LIST_REQUESTED: u32 = 0;
/// `covrank_client_ranking_entries`: the pending observations, lowest contribution first.
pub const COVRANK_LIST_PENDING: u32 = 1;

/// How to connect. Fill it with `covrank_connect_options_init`, then change fields.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct covrank_connect_options {
    /// `COVRANK_ROLE_CONTROL` (default) or `COVRANK_ROLE_MONITOR`
    pub role: u32,
    /// `COVRANK_WAIT_SLEEP` (default) or `COVRANK_WAIT_SPIN`
    pub wait: u32,
    /// this host's id (non-zero, unique among the instance's hosts); 0 (default) picks a fresh one
    pub host_id: u64,
    /// how long connecting waits for the service, in milliseconds (default 10 000)
    pub connect_timeout_ms: u32,
    /// 1 (default): wake the service after each send; 0 for a spinning service
    pub notify_service: u8,
    /// 1: let iceoryx2 install SIGINT/SIGTERM handlers in this process; 0 (default): leave
    /// signals to the host
    pub handle_signals: u8,
    /// zero
    pub _pad: [u8; 2],
}

/// A new observation (state requested).
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct covrank_observation {
    /// map x (east), metres
    pub x: f64,
    /// map y (north), metres
    pub y: f64,
    /// centre of the field of view, degrees clockwise from north
    pub azimuth_deg: f64,
    /// cost (> 0); 0 means 1.0
    pub cost: f64,
    /// observation id (unique among live observations)
    pub id: u32,
    /// instrument index (`covrank_client_instrument` looks it up by name)
    pub instrument: u16,
    /// zero
    pub _pad: u16,
}

/// A rectangle of working-grid cells: rows `row0 .. row0 + rows`, columns `col0 .. col0 + cols`.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct covrank_window {
    /// first row
    pub row0: u32,
    /// first column
    pub col0: u32,
    /// number of rows
    pub rows: u32,
    /// number of columns
    pub cols: u32,
}

/// What a client knows about itself and the service.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct covrank_client_status {
    /// this host's id (in every message it sends)
    pub host_id: u64,
    /// the service epoch last seen
    pub epoch: u64,
    /// the sequence number the next message will carry
    pub next_sequence: u64,
    /// rankings overwritten before this client read them
    pub rankings_missed: u64,
    /// `COVRANK_ROLE_CONTROL` or `COVRANK_ROLE_MONITOR`
    pub role: u32,
    /// 1 once a message of another epoch arrived (the service restarted: resync)
    pub epoch_changed: u8,
    /// 1 once the service's death was observed
    pub service_gone: u8,
    /// zero
    pub _pad: [u8; 2],
}

/// A read-only view of the host's copy of a coverage matrix, valid until
/// `covrank_coverage_release` (no copy: `values` points into the client).
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct covrank_coverage_view {
    /// version, geometry, score, epoch and last sequence (its window is the whole grid)
    pub header: wire::CoverageHeader,
    /// `len` row-major values (`header.rows * header.cols`)
    pub values: *const f32,
    /// number of values
    pub len: usize,
}

/// A connected host (opaque). Created by `covrank_client_connect`, destroyed by
/// `covrank_client_free`.
#[allow(non_camel_case_types)]
#[derive(Debug)]
pub struct covrank_client {
    client: Client,
    /// the ranking of the last wait
    ranking: Option<Ranking>,
    /// acquired coverage views, [executed, pending]
    held: [bool; 2],
}

/// A loaned grid in shared memory (opaque). Created by `covrank_client_loan_grid`, consumed by
/// `covrank_grid_loan_send` or `covrank_grid_loan_discard`.
#[allow(non_camel_case_types)]
#[derive(Debug)]
pub struct covrank_grid_loan {
    loan: GridLoan,
}

fn ms(timeout_ms: u32) -> Duration {
    Duration::from_millis(u64::from(timeout_ms))
}

/// Writes `v` to `out` unless `out` is NULL (optional out-parameters).
///
/// # Safety
/// `out` is NULL or valid for a write of `T`.
unsafe fn put<T>(out: *mut T, v: T) {
    if !out.is_null() {
        // SAFETY: non-null, and the caller guarantees it is valid for writes.
        unsafe { out.write(v) };
    }
}

/// Writes `v` to a required out-parameter.
///
/// # Safety
/// `out` is NULL (refused) or valid for a write of `T`.
unsafe fn put_req<T>(out: *mut T, v: T, what: &str) -> Result<(), Fail> {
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
unsafe fn text<'a>(s: *const c_char, what: &str) -> Result<&'a str, Fail> {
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
unsafe fn client<'a>(c: *mut covrank_client, receiving: bool) -> Result<&'a mut covrank_client, Fail> {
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

fn window(w: &covrank_window) -> Window {
    Window { row0: w.row0, col0: w.col0, rows: w.rows, cols: w.cols }
}

fn grid_kind(kind: u16, scope: u16) -> Result<(GridKind, GridScope), Fail> {
    let k = GridKind::try_from(kind).map_err(|e| Fail::arg(e.to_string()))?;
    let s = GridScope::try_from(scope).map_err(|e| Fail::arg(e.to_string()))?;
    Ok((k, s))
}

/// Stores the ranking and copies its header out.
///
/// # Safety
/// `out` is NULL or valid for a write.
unsafe fn keep(h: &mut covrank_client, r: Ranking, out: *mut wire::RankingHeader) {
    // SAFETY: the caller's guarantee.
    unsafe { put(out, r.header) };
    h.ranking = Some(r);
}

/// The failure of a wait. A timeout while the service is dead becomes
/// `COVRANK_ERROR_SERVICE_GONE`: iceoryx2 reports a dead node's notifier only once someone cleans
/// the dead node up, so a timed-out wait runs the cleanup and takes in the event it raises.
fn waited(h: &mut covrank_client, e: ClientError) -> Fail {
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

// ---------------------------------------------------------------------------------------------
// The library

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

// ---------------------------------------------------------------------------------------------
// Connect and close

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

// ---------------------------------------------------------------------------------------------
// Events and requests (send only: wait with covrank_client_call / _wait_answer / _wait_ranking)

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

// ---------------------------------------------------------------------------------------------
// Waiting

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
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, true) }?;
        let r = h.client.full_ranking(ms(timeout_ms)).map_err(|e| waited(h, e))?;
        // SAFETY: the caller's guarantee.
        unsafe { keep(h, r, header) };
        Ok(())
    })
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
    guard(|| {
        // SAFETY: registry-checked.
        let h = unsafe { self::client(client, true) }?;
        let r = h.client.resync(ms(timeout_ms)).map_err(|e| waited(h, e))?;
        // SAFETY: the caller's guarantee.
        unsafe { keep(h, r, header) };
        Ok(())
    })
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

// ---------------------------------------------------------------------------------------------
// Grids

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

// ---------------------------------------------------------------------------------------------
// Coverage views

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
