//! Validation at the service edge: wire integers and floats become engine types here, and only
//! here. Nothing from the host is trusted; every refusal names the field at fault.

use covrank_ipc_types as wire;

use super::adapter::{Event, ObsState, ObservationSpec, RankEntry, Rejection};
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

/// A validated request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RequestKind {
    /// publish the full ranking
    FullRanking,
    /// new sequence baseline + full ranking + coverage
    Resync,
}

fn reject(code: u16, field: &'static str, message: String) -> Rejection {
    Rejection { code, field, message }
}

fn finite(value: f64, field: &'static str) -> Result<f64, Rejection> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(reject(wire::ERR_NON_FINITE, field, format!("{field} is {value}, not a finite number")))
    }
}

/// An observation event into an engine event.
pub fn decode_event(ev: &wire::ObservationEvent, ctx: &EdgeContext) -> Result<Event, Rejection> {
    let id = ev.id;
    Ok(match ev.kind {
        wire::EVENT_ADD => {
            let x = finite(ev.x, "x")?;
            let y = finite(ev.y, "y")?;
            let azimuth_deg = finite(ev.azimuth_deg, "azimuth_deg")?;
            let cost = if ev.cost == 0.0 { 1.0 } else { finite(ev.cost, "cost")? };
            if cost <= 0.0 {
                return Err(reject(wire::ERR_BAD_COST, "cost", format!("cost {cost} is not positive")));
            }
            if usize::from(ev.instrument) >= ctx.instruments {
                return Err(reject(
                    wire::ERR_UNKNOWN_INSTRUMENT,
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
        wire::EVENT_SCHEDULE => Event::Schedule(id),
        wire::EVENT_UNSCHEDULE => Event::Unschedule(id),
        wire::EVENT_COMMIT => Event::Commit(id),
        wire::EVENT_EXECUTE => Event::Execute(id),
        wire::EVENT_RESCIND => Event::Rescind(id),
        wire::EVENT_WITHDRAW => Event::Withdraw(id),
        k => return Err(reject(wire::ERR_UNKNOWN_KIND, "kind", format!("unknown event kind {k}"))),
    })
}

/// A grid sample (header + slice) into a terrain or priority patch. The values are copied once,
/// after every check passed.
pub fn decode_grid(h: &wire::GridHeader, values: &[f32], ctx: &EdgeContext) -> Result<Event, Rejection> {
    let g = &ctx.geometry;
    let terrain = match h.kind {
        wire::GRID_TERRAIN => true,
        wire::GRID_PRIORITY => false,
        k => return Err(reject(wire::ERR_UNKNOWN_KIND, "kind", format!("unknown grid kind {k}"))),
    };
    if h.scope != wire::GRID_FULL && h.scope != wire::GRID_PATCH {
        return Err(reject(wire::ERR_UNKNOWN_SCOPE, "scope", format!("unknown grid scope {}", h.scope)));
    }
    if h.cell_size != 0.0 && !(h.cell_size - g.cell_size).abs().le(&(1e-9 * g.cell_size)) {
        return Err(reject(
            wire::ERR_BAD_GEOMETRY,
            "cell_size",
            format!("cell size {} but the working grid's is {}", h.cell_size, g.cell_size),
        ));
    }
    let (row0, col0, rows, cols) = (h.row0 as usize, h.col0 as usize, h.rows as usize, h.cols as usize);
    if h.scope == wire::GRID_FULL {
        for (field, got, want) in [("row0", row0, 0), ("col0", col0, 0), ("rows", rows, g.rows), ("cols", cols, g.cols)]
        {
            if got != want {
                return Err(reject(
                    wire::ERR_BAD_GEOMETRY,
                    field,
                    format!("a full grid needs {field} = {want}, got {got}"),
                ));
            }
        }
    }
    let expected = rows.checked_mul(cols);
    if expected != Some(values.len()) {
        return Err(reject(
            wire::ERR_BAD_SLICE_LENGTH,
            "values",
            format!("header says {rows} x {cols} but the slice holds {} values", values.len()),
        ));
    }
    if rows == 0 || cols == 0 {
        let field = if rows == 0 { "rows" } else { "cols" };
        return Err(reject(wire::ERR_PATCH_OUTSIDE, field, format!("patch of {rows} x {cols} cells is empty")));
    }
    for (field, start, len, limit) in [("row0", row0, rows, g.rows), ("col0", col0, cols, g.cols)] {
        if start >= limit {
            return Err(reject(wire::ERR_PATCH_OUTSIDE, field, format!("{field} = {start} is outside 0..{limit}")));
        }
        if start + len > limit {
            let size_field = if field == "row0" { "rows" } else { "cols" };
            return Err(reject(
                wire::ERR_PATCH_OUTSIDE,
                size_field,
                format!("{field} + {size_field} = {} exceeds {limit}", start + len),
            ));
        }
    }
    if terrain {
        if let Some(v) = values.iter().find(|v| v.is_infinite()) {
            return Err(reject(
                wire::ERR_NON_FINITE,
                "values",
                format!("terrain value {v} (NaN = unknown is allowed)"),
            ));
        }
    } else if let Some(v) = values.iter().find(|v| !(0.0..=1.0).contains(*v)) {
        return Err(reject(wire::ERR_PRIORITY_OUT_OF_RANGE, "values", format!("priority {v} is outside [0, 1]")));
    }
    let patch = GridPatch { window: CellWindow { row0, col0, rows, cols }, values: values.to_vec() };
    Ok(if terrain { Event::TerrainPatch(patch) } else { Event::PriorityPatch(patch) })
}

/// A request into its kind.
pub fn decode_request(r: &wire::Request) -> Result<RequestKind, Rejection> {
    match r.kind {
        wire::REQUEST_FULL_RANKING => Ok(RequestKind::FullRanking),
        wire::REQUEST_RESYNC => Ok(RequestKind::Resync),
        k => Err(reject(wire::ERR_UNKNOWN_KIND, "kind", format!("unknown request kind {k}"))),
    }
}

/// An engine ranking entry on the wire.
pub fn wire_entry(e: &RankEntry) -> wire::RankEntry {
    wire::RankEntry { contribution: e.contribution, cost: e.cost, id: e.id, state: wire_state(e.state), _pad: [0; 3] }
}

/// An engine state on the wire.
pub fn wire_state(s: ObsState) -> u8 {
    match s {
        ObsState::Requested => wire::STATE_REQUESTED,
        ObsState::Pending => wire::STATE_PENDING,
        ObsState::Committed => wire::STATE_COMMITTED,
        ObsState::Executed => wire::STATE_EXECUTED,
    }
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
        wire::GridHeader { sequence: 1, version: 1, cell_size: 0.0, row0, col0, rows, cols, kind, scope, _pad: 0 }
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
        let cases: [(Mutate, u16, &str); 7] = [
            (|e| e.kind = 42, wire::ERR_UNKNOWN_KIND, "kind"),
            (|e| e.x = f64::NAN, wire::ERR_NON_FINITE, "x"),
            (|e| e.y = f64::INFINITY, wire::ERR_NON_FINITE, "y"),
            (|e| e.azimuth_deg = f64::NAN, wire::ERR_NON_FINITE, "azimuth_deg"),
            (|e| e.cost = -1.0, wire::ERR_BAD_COST, "cost"),
            (|e| e.cost = f64::NAN, wire::ERR_NON_FINITE, "cost"),
            (|e| e.instrument = 2, wire::ERR_UNKNOWN_INSTRUMENT, "instrument"),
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
            (hdr(7, wire::GRID_PATCH, 0, 0, 2, 2), &four[..], wire::ERR_UNKNOWN_KIND, "kind"),
            (hdr(wire::GRID_TERRAIN, 9, 0, 0, 2, 2), &four[..], wire::ERR_UNKNOWN_SCOPE, "scope"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 0, 0, 2, 3), &four[..], wire::ERR_BAD_SLICE_LENGTH, "values"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 10, 0, 2, 2), &four[..], wire::ERR_PATCH_OUTSIDE, "row0"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 9, 0, 2, 2), &four[..], wire::ERR_PATCH_OUTSIDE, "rows"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 0, 19, 2, 2), &four[..], wire::ERR_PATCH_OUTSIDE, "cols"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 0, 0, 0, 0), &[][..], wire::ERR_PATCH_OUTSIDE, "rows"),
            (hdr(wire::GRID_TERRAIN, wire::GRID_FULL, 0, 0, 2, 2), &four[..], wire::ERR_BAD_GEOMETRY, "rows"),
            (
                hdr(wire::GRID_PRIORITY, wire::GRID_PATCH, 0, 0, 2, 2),
                &[0.0, 1.5, 0.0, 0.0][..],
                wire::ERR_PRIORITY_OUT_OF_RANGE,
                "values",
            ),
            (
                hdr(wire::GRID_PRIORITY, wire::GRID_PATCH, 0, 0, 2, 2),
                &[0.0, f32::NAN, 0.0, 0.0][..],
                wire::ERR_PRIORITY_OUT_OF_RANGE,
                "values",
            ),
            (
                hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, 0, 0, 2, 2),
                &[0.0, f32::INFINITY, 0.0, 0.0][..],
                wire::ERR_NON_FINITE,
                "values",
            ),
            (
                hdr(wire::GRID_TERRAIN, wire::GRID_PATCH, u32::MAX, 0, u32::MAX, u32::MAX),
                &four[..],
                wire::ERR_BAD_SLICE_LENGTH,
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
        use crate::engine::EngineErrorKind as K;
        for (kind, code) in [
            (K::DuplicateId, wire::ERR_DUPLICATE_ID),
            (K::UnknownId, wire::ERR_UNKNOWN_ID),
            (K::InvalidTransition, wire::ERR_INVALID_TRANSITION),
            (K::UnknownInstrument, wire::ERR_UNKNOWN_INSTRUMENT),
            (K::NonFinite, wire::ERR_NON_FINITE),
            (K::OutsideGrid, wire::ERR_OUTSIDE_GRID),
            (K::PatchOutside, wire::ERR_PATCH_OUTSIDE),
            (K::PatchLength, wire::ERR_PATCH_LENGTH),
            (K::PriorityOutOfRange, wire::ERR_PRIORITY_OUT_OF_RANGE),
            (K::BadCost, wire::ERR_BAD_COST),
            (K::UnknownGround, wire::ERR_UNKNOWN_GROUND),
            (K::Other, wire::ERR_OTHER),
        ] {
            assert_eq!(kind as u16, code, "{kind:?}");
        }
    }

    #[test]
    fn requests_decode() {
        let mut r = wire::Request { sequence: 1, kind: wire::REQUEST_RESYNC, _pad: [0; 6] };
        assert_eq!(decode_request(&r), Ok(RequestKind::Resync));
        r.kind = 0;
        assert_eq!(decode_request(&r).expect_err("refused").code, wire::ERR_UNKNOWN_KIND);
    }
}
