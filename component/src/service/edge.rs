//! Validation at the service edge: wire integers and floats become engine types here, and only
//! here. Nothing from the host is trusted; every refusal names the field at fault.

use covrank_ipc_types::{self as wire, ErrorCode, EventKind, GridKind, GridScope, RequestKind, WireState};

use super::ServiceConfig;
use super::adapter::{Event, Instrument, ObsState, ObservationSpec, RankEntry, RankingEngine, Rejection};
use crate::engine::grid::{CellWindow, GridGeometry, GridPatch};
use crate::engine::math::Point2;

/// What the edge needs to know about the engine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeContext {
    /// working-grid geometry
    pub geometry: GridGeometry,
    /// number of instruments
    pub instruments: usize,
}

fn reject(code: ErrorCode, field: &'static str, message: String) -> Rejection {
    Rejection { code, field, message }
}

fn finite(value: f64, field: &'static str) -> Result<f64, Rejection> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(reject(ErrorCode::NonFinite, field, format!("{field} is {value}, not a finite number")))
    }
}

/// An observation event into an engine event.
pub fn decode_event(ev: &wire::ObservationEvent, ctx: &EdgeContext) -> Result<Event, Rejection> {
    let id = ev.id;
    let kind = EventKind::try_from(ev.kind).map_err(|e| reject(ErrorCode::UnknownKind, "kind", e.to_string()))?;
    Ok(match kind {
        EventKind::Add => {
            let x = finite(ev.x, "x")?;
            let y = finite(ev.y, "y")?;
            let azimuth_deg = finite(ev.azimuth_deg, "azimuth_deg")?;
            let cost = if ev.cost == 0.0 { 1.0 } else { finite(ev.cost, "cost")? };
            if cost <= 0.0 {
                return Err(reject(ErrorCode::BadCost, "cost", format!("cost {cost} is not positive")));
            }
            if usize::from(ev.instrument) >= ctx.instruments {
                return Err(reject(
                    ErrorCode::UnknownInstrument,
                    "instrument",
                    format!("instrument index {} but the service has {} instruments", ev.instrument, ctx.instruments),
                ));
            }
            Event::Add(ObservationSpec {
                id,
                instrument: ev.instrument,
                position: Point2::new(x, y),
                azimuth_deg,
                cost,
            })
        }
        EventKind::Schedule => Event::Schedule(id),
        EventKind::Unschedule => Event::Unschedule(id),
        EventKind::Commit => Event::Commit(id),
        EventKind::Execute => Event::Execute(id),
        EventKind::Rescind => Event::Rescind(id),
        EventKind::Withdraw => Event::Withdraw(id),
    })
}

/// A grid sample (header + slice) into a terrain or priority patch. The values are copied once,
/// after every check passed.
pub fn decode_grid(h: &wire::GridHeader, values: &[f32], ctx: &EdgeContext) -> Result<Event, Rejection> {
    let g = &ctx.geometry;
    let kind = GridKind::try_from(h.kind).map_err(|e| reject(ErrorCode::UnknownKind, "kind", e.to_string()))?;
    let scope = GridScope::try_from(h.scope).map_err(|e| reject(ErrorCode::UnknownScope, "scope", e.to_string()))?;
    let terrain = kind == GridKind::Terrain;
    if h.cell_size != 0.0 && !(h.cell_size - g.cell_size).abs().le(&(1e-9 * g.cell_size)) {
        return Err(reject(
            ErrorCode::BadGeometry,
            "cell_size",
            format!("cell size {} but the working grid's is {}", h.cell_size, g.cell_size),
        ));
    }
    let (row0, col0, rows, cols) = (h.row0 as usize, h.col0 as usize, h.rows as usize, h.cols as usize);
    if scope == GridScope::Full {
        for (field, got, want) in [("row0", row0, 0), ("col0", col0, 0), ("rows", rows, g.rows), ("cols", cols, g.cols)]
        {
            if got != want {
                return Err(reject(
                    ErrorCode::BadGeometry,
                    field,
                    format!("a full grid needs {field} = {want}, got {got}"),
                ));
            }
        }
    }
    let expected = rows.checked_mul(cols);
    if expected != Some(values.len()) {
        return Err(reject(
            ErrorCode::BadSliceLength,
            "values",
            format!("header says {rows} x {cols} but the slice holds {} values", values.len()),
        ));
    }
    if rows == 0 || cols == 0 {
        let field = if rows == 0 { "rows" } else { "cols" };
        return Err(reject(ErrorCode::PatchOutside, field, format!("patch of {rows} x {cols} cells is empty")));
    }
    for (field, start, len, limit) in [("row0", row0, rows, g.rows), ("col0", col0, cols, g.cols)] {
        if start >= limit {
            return Err(reject(ErrorCode::PatchOutside, field, format!("{field} = {start} is outside 0..{limit}")));
        }
        if start + len > limit {
            let size_field = if field == "row0" { "rows" } else { "cols" };
            return Err(reject(
                ErrorCode::PatchOutside,
                size_field,
                format!("{field} + {size_field} = {} exceeds {limit}", start + len),
            ));
        }
    }
    if terrain {
        if let Some(v) = values.iter().find(|v| v.is_infinite()) {
            return Err(reject(
                ErrorCode::NonFinite,
                "values",
                format!("terrain value {v} (NaN = unknown is allowed)"),
            ));
        }
    } else if let Some(v) = values.iter().find(|v| !(0.0..=1.0).contains(*v)) {
        return Err(reject(ErrorCode::PriorityOutOfRange, "values", format!("priority {v} is outside [0, 1]")));
    }
    let patch = GridPatch { window: CellWindow { row0, col0, rows, cols }, values: values.to_vec() };
    Ok(if terrain { Event::TerrainPatch(patch) } else { Event::PriorityPatch(patch) })
}

/// A request into its kind.
pub fn decode_request(r: &wire::Request) -> Result<RequestKind, Rejection> {
    RequestKind::try_from(r.kind).map_err(|e| reject(ErrorCode::UnknownKind, "kind", e.to_string()))
}

/// An engine ranking entry on the wire.
pub fn wire_entry(e: &RankEntry) -> wire::RankEntry {
    wire::RankEntry { contribution: e.contribution, cost: e.cost, id: e.id, state: wire_state(e.state), _pad: [0; 3] }
}

/// An engine state on the wire.
pub fn wire_state(s: ObsState) -> u8 {
    match s {
        ObsState::Requested => WireState::Requested,
        ObsState::Pending => WireState::Pending,
        ObsState::Committed => WireState::Committed,
        ObsState::Executed => WireState::Executed,
    }
    .code()
}

/// An instrument of the catalogue on the wire; refused when it does not fit the fixed layout.
pub fn wire_instrument(index: usize, i: &Instrument) -> Result<wire::InstrumentInfo, String> {
    let knots = i.profile.knots();
    if knots.len() > wire::MAX_KNOTS {
        return Err(format!(
            "instrument {:?} has {} profile knots, the descriptor carries {}",
            i.name,
            knots.len(),
            wire::MAX_KNOTS
        ));
    }
    let mut info = wire::InstrumentInfo {
        mast_height: i.mast_height,
        target_height: i.target_height,
        fov_deg: i.fov.width_deg,
        min_elevation_deg: i.fov.min_elevation_deg.unwrap_or(0.0),
        max_elevation_deg: i.fov.max_elevation_deg.unwrap_or(0.0),
        index: u16::try_from(index).map_err(|_| format!("instrument index {index} does not fit u16"))?,
        knot_count: knots.len() as u16,
        flags: 0,
        ..Default::default()
    };
    if i.fov.min_elevation_deg.is_some() {
        info.flags |= wire::INSTRUMENT_FLAG_MIN_ELEVATION;
    }
    if i.fov.max_elevation_deg.is_some() {
        info.flags |= wire::INSTRUMENT_FLAG_MAX_ELEVATION;
    }
    if !info.set_name(&i.name) {
        return Err(format!("instrument name {:?} is longer than {} bytes", i.name, wire::INSTRUMENT_NAME_LEN - 1));
    }
    for (slot, k) in info.knots.iter_mut().zip(knots) {
        *slot = wire::ProfileKnot { distance: k.distance, quality: k.quality };
    }
    Ok(info)
}

/// The descriptor of a service (its `controller` is filled in when published).
pub fn descriptor<E: RankingEngine>(
    engine: &E,
    config: &ServiceConfig,
    epoch: u64,
) -> Result<wire::Descriptor, String> {
    let instruments = engine.instruments();
    if instruments.len() > wire::MAX_INSTRUMENTS {
        return Err(format!("{} instruments, the descriptor carries {}", instruments.len(), wire::MAX_INSTRUMENTS));
    }
    let g = engine.geometry();
    let c32 = |n: usize| u32::try_from(n).unwrap_or(u32::MAX);
    let mut d = wire::Descriptor {
        wire_version: wire::WIRE_VERSION,
        instrument_count: c32(instruments.len()),
        epoch,
        controller: wire::NO_HOST,
        cell_size: g.cell_size,
        origin_x: g.origin_x,
        origin_y: g.origin_y,
        rows: c32(g.rows),
        cols: c32(g.cols),
        top_k: c32(config.top_k),
        max_monitors: c32(config.max_monitors),
        event_buffer: c32(wire::EVENT_BUFFER),
        grid_buffer: c32(wire::GRID_BUFFER),
        request_buffer: c32(wire::REQUEST_BUFFER),
        answer_buffer: c32(wire::ANSWER_BUFFER),
        ranking_buffer: c32(wire::RANKING_BUFFER),
        window_cells: c32(config.window_cells),
        keyframe_interval_ms: u32::try_from(config.keyframe_interval.as_millis()).unwrap_or(u32::MAX),
        height_frame: wire::HEIGHT_FRAME_Z_UP,
        ..Default::default()
    };
    d.set_crate_version(env!("CARGO_PKG_VERSION"));
    for (slot, (index, i)) in d.instruments.iter_mut().zip(instruments.iter().enumerate()) {
        *slot = wire_instrument(index, i)?;
    }
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctx() -> EdgeContext {
        EdgeContext { geometry: GridGeometry::new(10, 20, 0.5, 0.0, 5.0).expect("geometry"), instruments: 2 }
    }

    fn add() -> wire::ObservationEvent {
        wire::ObservationEvent {
            sequence: 1,
            host: 1,
            x: 1.0,
            y: 2.0,
            azimuth_deg: 0.0,
            cost: 0.0,
            id: 9,
            kind: wire::EVENT_ADD,
            instrument: 1,
        }
    }

    fn hdr(kind: u16, scope: u16, row0: u32, col0: u32, rows: u32, cols: u32) -> wire::GridHeader {
        wire::GridHeader {
            sequence: 1,
            host: 1,
            version: 1,
            cell_size: 0.0,
            row0,
            col0,
            rows,
            cols,
            kind,
            scope,
            _pad: 0,
        }
    }

    #[test]
    fn events_decode_and_bad_fields_are_named() {
        match decode_event(&add(), &ctx()) {
            Ok(Event::Add(spec)) => {
                assert_eq!(spec.cost, 1.0);
                assert_eq!(spec.instrument, 1);
                assert_eq!(spec.position, Point2::new(1.0, 2.0));
            }
            other => panic!("unexpected {other:?}"),
        }
        type Mutate = fn(&mut wire::ObservationEvent);
        let cases: [(Mutate, ErrorCode, &str); 7] = [
            (|e| e.kind = 42, ErrorCode::UnknownKind, "kind"),
            (|e| e.x = f64::NAN, ErrorCode::NonFinite, "x"),
            (|e| e.y = f64::INFINITY, ErrorCode::NonFinite, "y"),
            (|e| e.azimuth_deg = f64::NAN, ErrorCode::NonFinite, "azimuth_deg"),
            (|e| e.cost = -1.0, ErrorCode::BadCost, "cost"),
            (|e| e.cost = f64::NAN, ErrorCode::NonFinite, "cost"),
            (|e| e.instrument = 2, ErrorCode::UnknownInstrument, "instrument"),
        ];
        for (mutate, code, field) in cases {
            let mut e = add();
            mutate(&mut e);
            let r = decode_event(&e, &ctx()).expect_err("refused");
            assert_eq!((r.code, r.field), (code, field), "{}", r.message);
        }
        let mut e = add();
        e.kind = wire::EVENT_WITHDRAW;
        e.x = f64::NAN; // ignored for id-only kinds
        assert_eq!(decode_event(&e, &ctx()), Ok(Event::Withdraw(9)));
    }

    #[test]
    fn grids_decode_and_bad_fields_are_named() {
        let full = vec![0.5f32; 200];
        assert!(matches!(
            decode_grid(&hdr(wire::GRID_PRIORITY, wire::GRID_FULL, 0, 0, 10, 20), &full, &ctx()),
            Ok(Event::PriorityPatch(p)) if p.window == CellWindow { row0: 0, col0: 0, rows: 10, cols: 20 }
        ));
        let four = [1.0f32; 4];
        let cases = [
            (hdr(7, wire::GRID_PATCH, 0, 0, 2, 2), &four[..], ErrorCode::UnknownKind, "kind"),
            (hdr(wire::GRID_TERRAIN, 9, 0, 0, 2, 2), &four[..], ErrorCode::UnknownScope, "scope"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 0, 0, 2, 3), &four[..], ErrorCode::BadSliceLength, "values"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 10, 0, 2, 2), &four[..], ErrorCode::PatchOutside, "row0"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 9, 0, 2, 2), &four[..], ErrorCode::PatchOutside, "rows"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 0, 19, 2, 2), &four[..], ErrorCode::PatchOutside, "cols"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 0, 0, 0, 0), &[][..], ErrorCode::PatchOutside, "rows"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_FULL, 0, 0, 2, 2), &four[..], ErrorCode::BadGeometry, "rows"),
            (
                hdr(wire::GRID_PRIORITY, wire::GRID_PATCH, 0, 0, 2, 2),
                &[0.0, 1.5, 0.0, 0.0][..],
                ErrorCode::PriorityOutOfRange,
                "values",
            ),
            (
                hdr(wire::GRID_PRIORITY, wire::GRID_PATCH, 0, 0, 2, 2),
                &[0.0, f32::NAN, 0.0, 0.0][..],
                ErrorCode::PriorityOutOfRange,
                "values",
            ),
            (
                hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 0, 0, 2, 2),
                &[0.0, f32::INFINITY, 0.0, 0.0][..],
                ErrorCode::NonFinite,
                "values",
            ),
            (
                hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, u32::MAX, 0, u32::MAX, u32::MAX),
                &four[..],
                ErrorCode::BadSliceLength,
                "values",
            ),
        ];
        for (h, values, code, field) in cases {
            let r = decode_grid(&h, values, &ctx()).expect_err("refused");
            assert_eq!((r.code, r.field), (code, field), "{h:?}: {}", r.message);
        }
        let mut h = hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 0, 0, 2, 2);
        h.cell_size = 1.0;
        assert_eq!(decode_grid(&h, &four, &ctx()).expect_err("refused").field, "cell_size");
        h.cell_size = 0.5;
        let nan_ok = [f32::NAN, 1.0, 2.0, 3.0];
        assert!(matches!(decode_grid(&h, &nan_ok, &ctx()), Ok(Event::TerrainPatch(_))));
    }

    #[test]
    fn wire_codes_mirror_engine_error_kinds() {
        use super::super::adapter::wire_code;
        use crate::engine::EngineErrorKind as K;
        for (kind, code) in [
            (K::DuplicateId, ErrorCode::DuplicateId),
            (K::UnknownId, ErrorCode::UnknownId),
            (K::InvalidTransition, ErrorCode::InvalidTransition),
            (K::UnknownInstrument, ErrorCode::UnknownInstrument),
            (K::NonFinite, ErrorCode::NonFinite),
            (K::OutsideGrid, ErrorCode::OutsideGrid),
            (K::PatchOutside, ErrorCode::PatchOutside),
            (K::PatchLength, ErrorCode::PatchLength),
            (K::PriorityOutOfRange, ErrorCode::PriorityOutOfRange),
            (K::BadCost, ErrorCode::BadCost),
            (K::UnknownGround, ErrorCode::UnknownGround),
            (K::Other, ErrorCode::Other),
        ] {
            assert_eq!(wire_code(kind), code, "{kind:?}");
            // the engine's own numbering agrees (it predates the mapping)
            assert_eq!(kind.code(), code.code(), "{kind:?}");
        }
    }

    #[test]
    fn requests_decode() {
        let mut r = wire::Request { sequence: 1, host: 1, kind: wire::REQUEST_RESYNC, _pad: [0; 6] };
        assert_eq!(decode_request(&r), Ok(RequestKind::Resync));
        r.kind = 0;
        assert_eq!(decode_request(&r).expect_err("refused").code, ErrorCode::UnknownKind);
        r.kind = wire::REQUEST_CLAIM;
        assert_eq!(decode_request(&r), Ok(RequestKind::Claim));
    }
}
