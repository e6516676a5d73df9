//! The production viewshed's own tests (the conformance suite checks it against R3).

use super::line::beyond;
use super::*;
use crate::engine::visibility::SightOrigin;
use crate::engine::visibility::numeric::{ceil_fast, clamp0, floor_fast, split};

#[test]
fn split_is_floor_and_fraction() {
    for x in [0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 7.999999, 8.0, 123.456, 1e6 + 0.5, 4095.0] {
        let (a, f) = split(x);
        assert_eq!(a as Real, x.floor(), "{x}");
        assert_eq!(f, x - x.floor(), "{x}");
    }
    assert_eq!(clamp0(-0.3, 5.0), 0.0);
    assert_eq!(clamp0(7.0, 5.0), 5.0);
    assert_eq!(clamp0(2.5, 5.0), 2.5);
}

#[test]
fn the_fast_floor_and_ceil_are_the_library_ones() {
    let mut xs = vec![0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 3.0, 1e-300, -1e-300, 0.49999999999999994];
    xs.extend([4503599627370495.5, 2251799813685247.5, -2251799813685247.5, 1e300, -1e300]);
    xs.extend([Real::INFINITY, Real::NEG_INFINITY, 123456.789, -98765.4321, 7.0 - 1e-15, -7.0 + 1e-15]);
    xs.extend((0..2000).map(|i| (i as Real - 1000.0) * 0.37 + 0.001 * (i % 7) as Real));
    // (equal values; a zero's sign can differ, which no use of theirs sees)
    for x in xs {
        assert_eq!(floor_fast(x), x.floor(), "floor {x}");
        assert_eq!(ceil_fast(x), x.ceil(), "ceil {x}");
    }
    assert!(floor_fast(Real::NAN).is_nan() && ceil_fast(Real::NAN).is_nan());
    let req = ViewshedRequest {
        origin: SightOrigin { row: 10.3, col: 7.6, z: 0.0 },
        target_height: 0.0,
        max_distance_cells: 5.5,
        window: CellWindow { row0: 0, col0: 0, rows: 30, cols: 30 },
    };
    for (r, c) in (0..30).flat_map(|r| (0..30).map(move |c| (r, c))) {
        assert_eq!(beyond(&req, r, c), req.is_beyond(r, c), "({r}, {c})");
    }
}

/// Fills the scratch with `h` heights and `t` ridges, as a previous call could leave it.
fn poison(v: &mut ProductionViewshed, h: Real, t: f32) {
    const LEN: usize = 401 * 401;
    (v.h_rows, v.h_cols) = (vec![h; LEN], vec![h; LEN]);
    (v.t_rows, v.t_cols) = (vec![t; LEN], vec![t; LEN]);
}

#[test]
fn nothing_is_read_from_an_earlier_call() {
    // Each line copies only the heights its crossings can read and writes the ridges of its
    // whole span, nothing is initialised per call: scratch full of heights far above (below)
    // the eye and of other ridges must not change a single answer, for observers in the
    // middle and at the edges (the clamped crossings) of the grid, with and without a range.
    use crate::engine::terrain::SyntheticSite;
    let t = SyntheticSite::parse("synthetic:craters?seed=3&size=150&cell=0.5").expect("spec").generate();
    let g = t.geometry();
    let mut cases = 0;
    for (row, col) in [(75.3, 74.8), (0.2, 60.0), (149.4, 3.7), (40.0, 149.45), (10.5, 0.0), (120.0, 130.0)] {
        let p = crate::engine::math::Point2::new(g.origin_x + (col + 0.5) * 0.5, g.origin_y - (row + 0.5) * 0.5);
        let origin = SightOrigin::standing_at(&t, &p, 1.5).expect("observer");
        for range in [30.0, 70.0, Real::INFINITY] {
            let window =
                if range.is_finite() { g.window_within(&p, range * 0.5).expect("window") } else { g.full_window() };
            let req = ViewshedRequest { origin, target_height: 0.0, max_distance_cells: range, window };
            let mut fresh = vec![9u8; window.len()];
            let mut h = ProductionViewshed::new();
            h.compute(&t, &req, &mut fresh).expect("valid");
            if h.stats().propagated == 0 {
                // (a small box, answered by the ray sweep)
                continue;
            }
            for (hp, tp) in [(1e6, 0.97), (Real::NAN, 0.03), (-1e6, 0.5)] {
                poison(&mut h, hp, tp);
                let mut out = vec![9u8; window.len()];
                h.compute(&t, &req, &mut out).expect("valid");
                assert!(out == fresh, "observer ({row}, {col}), range {range}, scratch {hp} / {tp}");
                cases += 1;
            }
        }
    }
    assert_eq!(cases, 42, "cases propagated");
}
