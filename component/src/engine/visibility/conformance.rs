//! One test body, both viewsheds: [`ReferenceR3`] and [`ProductionViewshed`] through [`Viewshed`]
//! (expected answers on constructed terrain, bad input), then the production algorithm against
//! the oracle (real DEMs, random terrain, other tools' viewsheds).

use std::path::PathBuf;

use proptest::prelude::*;

use super::*;
use crate::engine::grid::GridGeometry;
use crate::engine::math::Point2;
use crate::engine::terrain::{read_raw_f32, shrink_lengths};

fn data_dir() -> PathBuf {
    crate::test_data::dir()
}

fn dem(name: &str) -> Grid<f32> {
    read_raw_f32(&data_dir().join(format!("{name}.f32"))).expect("shared DEM reads")
}

/// All implementations, fresh: the reference, the production viewshed, the ray sweep it uses for small boxes.
fn both() -> Vec<Box<dyn Viewshed>> {
    vec![Box::new(ReferenceR3::new()), Box::new(ProductionViewshed::new()), Box::new(RayViewshed::new())]
}

/// A `rows` x `cols` grid of 1 m cells with its top-left corner at (0, rows), heights from `f(r, c)`.
fn terrain(rows: usize, cols: usize, f: impl Fn(usize, usize) -> f32) -> Grid<f32> {
    let g = GridGeometry::new(rows, cols, 1.0, 0.0, rows as f64).expect("geometry");
    let data = (0..rows * cols).map(|i| f(i / cols, i % cols)).collect();
    Grid::from_vec(g, data).expect("grid")
}

/// Observer standing at the centre of cell (r, c) with an eye `height` above it.
fn eye(t: &Grid<f32>, r: usize, c: usize, height: f64) -> SightOrigin {
    SightOrigin::standing_at(t, &t.geometry().cell_center(r, c), height).expect("observer on the grid")
}

fn full(origin: SightOrigin, t: &Grid<f32>) -> ViewshedRequest {
    ViewshedRequest {
        origin,
        target_height: 0.0,
        max_distance_cells: f64::INFINITY,
        window: t.geometry().full_window(),
    }
}

fn run(v: &mut dyn Viewshed, t: &Grid<f32>, req: &ViewshedRequest) -> Vec<u8> {
    let mut out = vec![9u8; req.window.len()];
    v.compute(t, req, &mut out).expect("valid request");
    out
}

/// R3's answers and `v`'s over the whole plane `a r + b c` of `rows x cols` cells, the observer
/// `mast` over the ground at fractions (`fr` down, `fc` across) of the grid from its north-west
/// corner.
fn on_a_plane(
    (rows, cols): (usize, usize),
    (a, b): (f32, f32),
    (fr, fc): (f64, f64),
    mast: f64,
    v: &mut dyn Viewshed,
) -> (Vec<u8>, Vec<u8>) {
    let t = terrain(rows, cols, |r, c| a * r as f32 + b * c as f32);
    let p = Point2::new(fc * cols as f64 * 0.999, rows as f64 * (1.0 - fr * 0.999));
    let req = full(SightOrigin::standing_at(&t, &p, mast).expect("inside"), &t);
    (run(&mut ReferenceR3::new(), &t, &req), run(v, &t, &req))
}

/// Cells R3 (`a`) sees that `b` answers hidden, and cells R3 hides that `b` answers visible.
fn one_sided_misses(a: &[u8], b: &[u8]) -> (usize, usize) {
    let (vis, hid) = (Visibility::Visible.code(), Visibility::Hidden.code());
    a.iter().zip(b).fold((0, 0), |(vh, hv), (x, y)| {
        (vh + usize::from(*x == vis && *y == hid), hv + usize::from(*x == hid && *y == vis))
    })
}

/// (cells in range, cells where `a` and `b` agree among them)
fn agreement(a: &[u8], b: &[u8]) -> (usize, usize) {
    let n = a.iter().filter(|&&v| v != Visibility::Beyond.code()).count();
    let same = a.iter().zip(b).filter(|(x, y)| x == y && **x != Visibility::Beyond.code()).count();
    (n, same)
}

#[test]
fn flat_and_planar_terrain_is_entirely_visible() {
    let flat = terrain(31, 37, |_, _| 5.0);
    let tilted = terrain(31, 37, |r, c| 0.3 * r as f32 - 0.7 * c as f32 + 100.0);
    for v in &mut both() {
        for t in [&flat, &tilted] {
            for (r, c, h) in [(15, 18, 1.5), (0, 0, 1.5), (30, 36, 0.5), (7, 29, 2.0)] {
                let out = run(v.as_mut(), t, &full(eye(t, r, c, h), t));
                let hidden: Vec<usize> = (0..out.len()).filter(|&i| out[i] != 1).collect();
                assert!(
                    hidden.is_empty(),
                    "{}: hidden cells {hidden:?} on a plane seen from ({r}, {c}) at {h} m",
                    v.name()
                );
            }
        }
    }
}

#[test]
fn a_bowl_is_seen_entirely_from_inside() {
    // paraboloid: convex, every chord lies above the surface
    let bowl = terrain(41, 45, |r, c| 0.05 * ((r as f32 - 20.0).powi(2) + (c as f32 - 22.0).powi(2)));
    for v in &mut both() {
        for (r, c) in [(20, 22), (5, 9), (33, 40), (0, 44)] {
            let out = run(v.as_mut(), &bowl, &full(eye(&bowl, r, c, 1.5), &bowl));
            let hidden = out.iter().filter(|&&x| x != Visibility::Visible.code()).count();
            assert_eq!(hidden, 0, "{}: {hidden} hidden cells in a bowl seen from ({r}, {c})", v.name());
        }
    }
}

/// A 41 x 41 plain at 0 with a 10 m wall on column 10, rows 10..=30; the observer at (20, 2).
fn walled() -> (Grid<f32>, SightOrigin) {
    let t = terrain(41, 41, |r, c| if c == 10 && (10..=30).contains(&r) { 10.0 } else { 0.0 });
    let o = eye(&t, 20, 2, 1.5);
    (t, o)
}

#[test]
fn a_wall_hides_what_is_behind_it_and_nothing_beside_it() {
    let (t, o) = walled();
    for v in &mut both() {
        let out = run(v.as_mut(), &t, &full(o, &t));
        let at = |r: usize, c: usize| out[r * 41 + c];
        for r in 0..41 {
            for c in 0..41 {
                // where the sight line to (r, c) crosses the wall's column
                let y = 20.0 + (r as f64 - 20.0) * (10.0 - 2.0) / (c as f64 - 2.0);
                if c < 9 || (c >= 12 && !(7.0..=33.0).contains(&y)) {
                    assert_eq!(at(r, c), 1, "{}: ({r}, {c}) is in the open", v.name());
                } else if c >= 12 && (11.0..=29.0).contains(&y) {
                    assert_eq!(at(r, c), 0, "{}: ({r}, {c}) is behind the wall", v.name());
                }
            }
        }
        // the wall's own top is visible, and so is the plain right beside its ends
        assert_eq!(at(20, 10), 1);
        assert_eq!(at(5, 10), 1);
        assert_eq!(at(35, 10), 1);
    }
}

#[test]
fn a_pillar_casts_a_shadow_one_row_wide_at_the_pillar() {
    let t = terrain(41, 41, |r, c| if (r, c) == (20, 10) { 30.0 } else { 0.0 });
    let o = eye(&t, 20, 2, 1.5);
    for v in &mut both() {
        let out = run(v.as_mut(), &t, &full(o, &t));
        let at = |r: usize, c: usize| out[r * 41 + c];
        // the sight line to (r, c) crosses the pillar's column at row y; the pillar's grid lines
        // rise from 0 one row away to 30 on it
        for r in 0..41 {
            for c in 11..41 {
                let y = 20.0 + (r as f64 - 20.0) * (10.0 - 2.0) / (c as f64 - 2.0);
                if (y - 20.0).abs() >= 1.0 {
                    assert_eq!(at(r, c), 1, "{}: ({r}, {c}) is beside the pillar's shadow", v.name());
                } else if (y - 20.0).abs() <= 0.5 {
                    assert_eq!(at(r, c), 0, "{}: ({r}, {c}) is behind the pillar", v.name());
                }
            }
        }
        assert!((11..41).all(|c| at(20, c) == 0));
        for c in 0..=10 {
            assert_eq!(at(20, c), 1, "{}: (20, {c}) is in front of or on the pillar", v.name());
        }
    }
}

#[test]
fn unknown_posts_never_block_and_unknown_targets_are_hidden() {
    // a NaN "wall" in front of the observer hides nothing; the NaN cells themselves are hidden
    let t = terrain(25, 25, |r, c| if c == 8 && r > 3 { f32::NAN } else { 2.0 });
    let o = eye(&t, 12, 3, 0.0);
    for v in &mut both() {
        let out = run(v.as_mut(), &t, &full(o, &t));
        for (i, &x) in out.iter().enumerate() {
            let expected = if t.data()[i].is_nan() { 0 } else { 1 };
            assert_eq!(x, expected, "{}: cell {} {}", v.name(), i / 25, i % 25);
        }
    }
}

#[test]
fn the_beyond_ring_is_exactly_the_cells_out_of_range() {
    let t = terrain(30, 30, |r, c| ((r * 7 + c * 3) % 5) as f32 * 0.2);
    for v in &mut both() {
        for (r, c, d) in [(15, 15, 6.0), (2, 3, 10.5), (29, 0, 0.0), (10, 20, 100.0)] {
            let o = eye(&t, r, c, 1.5);
            let req = ViewshedRequest { max_distance_cells: d, ..full(o, &t) };
            let out = run(v.as_mut(), &t, &req);
            for rr in 0..30 {
                for cc in 0..30 {
                    let beyond = out[rr * 30 + cc] == Visibility::Beyond.code();
                    assert_eq!(beyond, req.is_beyond(rr, cc), "{}: ({rr}, {cc}) range {d}", v.name());
                    let dist = ((rr as f64 - o.row).powi(2) + (cc as f64 - o.col).powi(2)).sqrt();
                    assert_eq!(beyond, dist > d);
                }
            }
        }
    }
}

#[test]
fn windows_away_from_the_observer_match_the_full_answer() {
    let t = dem("volcano_maungawhau_10m");
    let o = SightOrigin::standing_at(&t, &Point2::new(275.0, 295.0), 1.5).expect("V1");
    let mut r3 = ReferenceR3::new();
    let whole = run(&mut r3, &t, &full(o, &t));
    let windows = [
        CellWindow { row0: 0, col0: 0, rows: 10, cols: 61 },
        CellWindow { row0: 60, col0: 40, rows: 27, cols: 21 },
        CellWindow { row0: 57, col0: 27, rows: 1, cols: 1 },
    ];
    for v in &mut both() {
        for w in windows {
            let req = ViewshedRequest { window: w, ..full(o, &t) };
            let out = run(v.as_mut(), &t, &req);
            let mut expected = Vec::new();
            for r in w.row0..w.row_end() {
                expected.extend_from_slice(&whole[r * 61 + w.col0..r * 61 + w.col_end()]);
            }
            let (n, same) = agreement(&expected, &out);
            assert!(same as f64 >= 0.995 * n as f64, "{}: window {w:?} agrees on {same} of {n}", v.name());
        }
    }
}

#[test]
fn bad_requests_are_refused_and_leave_the_output_alone() {
    let t = terrain(10, 12, |r, c| if (r, c) == (4, 4) { f32::NAN } else { 1.0 });
    let g = *t.geometry();
    let ok = full(eye(&t, 5, 5, 1.5), &t);
    type Case = (ViewshedRequest, usize, fn(&VisibilityError) -> bool);
    let cases: Vec<Case> = vec![
        (ViewshedRequest { origin: SightOrigin { row: f64::NAN, ..ok.origin }, ..ok }, g.len(), |e| {
            matches!(e, VisibilityError::NonFiniteObserver(..))
        }),
        (ViewshedRequest { origin: SightOrigin { col: 12.0, ..ok.origin }, ..ok }, g.len(), |e| {
            matches!(e, VisibilityError::ObserverOutsideGrid { .. })
        }),
        (ViewshedRequest { origin: SightOrigin { row: -0.6, ..ok.origin }, ..ok }, g.len(), |e| {
            matches!(e, VisibilityError::ObserverOutsideGrid { .. })
        }),
        (ViewshedRequest { target_height: -0.1, ..ok }, g.len(), |e| matches!(e, VisibilityError::BadHeight { .. })),
        (ViewshedRequest { target_height: f64::NAN, ..ok }, g.len(), |e| {
            matches!(e, VisibilityError::BadHeight { .. })
        }),
        (ViewshedRequest { max_distance_cells: -1.0, ..ok }, g.len(), |e| {
            matches!(e, VisibilityError::BadMaxDistance(_))
        }),
        (ViewshedRequest { max_distance_cells: f64::NAN, ..ok }, g.len(), |e| {
            matches!(e, VisibilityError::BadMaxDistance(_))
        }),
        (ok, g.len() - 1, |e| matches!(e, VisibilityError::OutputLength { expected: 120, actual: 119 })),
        (ViewshedRequest { window: CellWindow { row0: 5, col0: 0, rows: 6, cols: 12 }, ..ok }, 72, |e| {
            matches!(e, VisibilityError::WindowOutside(_))
        }),
        (ViewshedRequest { window: CellWindow { row0: 0, col0: 0, rows: 0, cols: 12 }, ..ok }, 0, |e| {
            matches!(e, VisibilityError::WindowOutside(_))
        }),
    ];
    for v in &mut both() {
        for (req, len, is_expected) in &cases {
            let mut out = vec![7u8; *len];
            let err = v.compute(&t, req, &mut out).expect_err("bad request");
            assert!(is_expected(&err), "{}: unexpected error {err:?} for {req:?}", v.name());
            assert!(!err.to_string().is_empty());
            assert!(out.iter().all(|&x| x == 7), "{}: output changed on error", v.name());
        }
    }
    // standing on the terrain: NaN or outside position, unknown ground, bad mast height
    let p = |x: f64, y: f64| Point2::new(x, y);
    assert!(matches!(
        SightOrigin::standing_at(&t, &p(f64::NAN, 1.0), 1.5),
        Err(VisibilityError::NonFiniteObserver(..))
    ));
    assert!(matches!(
        SightOrigin::standing_at(&t, &p(12.5, 5.0), 1.5),
        Err(VisibilityError::ObserverOutsideGrid { .. })
    ));
    assert!(matches!(SightOrigin::standing_at(&t, &p(4.5, 5.5), 1.5), Err(VisibilityError::UnknownGround { .. })));
    assert!(matches!(SightOrigin::standing_at(&t, &p(1.5, 5.5), -1.0), Err(VisibilityError::BadHeight { .. })));
    assert!(matches!(
        SightOrigin::standing_at(&t, &p(1.5, 5.5), f64::INFINITY),
        Err(VisibilityError::BadHeight { .. })
    ));
}

/// Deterministic observer positions spread over a grid (continuous, not only cell centres).
fn observers(g: &GridGeometry, n: usize, seed: u64) -> Vec<Point2> {
    let mut s = seed;
    let mut next = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let x = g.origin_x + next() * g.cols as f64 * g.cell_size;
            let y = g.origin_y - next() * g.rows as f64 * g.cell_size;
            Point2::new(x, y)
        })
        .collect()
}

/// Agreement of the sweep with R3 on a real DEM, for `n` observers with a 1.5 m mast; `radius` in
/// cells (None: the whole DEM). The DEM's heights are multiplied by `z_scale` (a flatter relief
/// under the same cells), then every length (cell size, origin, heights) is divided by `shrink`
/// (the same terrain at a smaller scale: 180 turns 90 m cells into a rover's 0.5 m). Returns
/// (cells, agreeing cells, worst observer's fraction, exact).
fn dem_agreement(name: &str, z_scale: f32, shrink: f64, n: usize, radius: Option<f64>) -> (usize, usize, f64, usize) {
    let mut t = dem(name);
    t.data_mut().iter_mut().for_each(|v| *v *= z_scale);
    let t = shrink_lengths(&t, shrink).expect("a valid factor");
    let g = *t.geometry();
    let (mut r3, mut sweep) = (ReferenceR3::new(), ProductionViewshed::new());
    let (mut cells, mut same, mut worst, mut exact) = (0, 0, 1.0f64, 0);
    for p in observers(&g, n, name.len() as u64) {
        let o = SightOrigin::standing_at(&t, &p, 1.5).expect("observer");
        let window = match radius {
            Some(rad) => g.window_within(&p, rad * g.cell_size).expect("cells in range"),
            None => g.full_window(),
        };
        let req = ViewshedRequest {
            origin: o,
            target_height: 0.0,
            max_distance_cells: radius.unwrap_or(f64::INFINITY),
            window,
        };
        let a = run(&mut r3, &t, &req);
        let b = run(&mut sweep, &t, &req);
        assert!(a.iter().zip(&b).all(|(x, y)| (*x == 2) == (*y == 2)), "{name}: Beyond differs");
        let (nn, ss) = agreement(&a, &b);
        cells += nn;
        same += ss;
        worst = worst.min(ss as f64 / nn as f64);
        exact += sweep.stats().exact;
    }
    eprintln!(
        "{name} z x{z_scale} lengths / {shrink} radius {radius:?}: {n} observers, agreement {:.3} % (worst observer {:.3} %), \
         {:.2} % of cells re-tested exactly",
        100.0 * same as f64 / cells as f64,
        100.0 * worst,
        100.0 * exact as f64 / cells as f64
    );
    (cells, same, worst, exact)
}

#[test]
fn sweep_agrees_with_r3_on_the_real_dems() {
    for (name, z_scale, shrink, n, radius) in [
        ("volcano_maungawhau_10m", 1.0, 1.0, 40, None),
        ("volcano_maungawhau_10m", 0.1, 1.0, 20, None),
        ("bci_bei_elev_5m", 1.0, 1.0, 25, None),
        ("jacksboro_tm_90m_330x330", 1.0, 1.0, 12, Some(100.0)),
        ("jacksboro_tm_90m_330x330", 0.01, 1.0, 12, Some(100.0)),
        // at rover scale: 0.5 m cells, 4.6 m of relief (the benchmark's second real case)
        ("jacksboro_tm_90m_330x330", 1.0, 180.0, 12, Some(100.0)),
        ("jacksboro_tm_90m_330x330", 1.0, 1.0, 2, None),
    ] {
        let (cells, same, worst, _) = dem_agreement(name, z_scale, shrink, n, radius);
        assert!(same as f64 >= 0.995 * cells as f64, "{name} x{z_scale} / {shrink}: {same} of {cells} agree");
        assert!(worst >= 0.99, "{name} x{z_scale} / {shrink}: worst observer agrees on {:.3} %", 100.0 * worst);
    }
}

#[test]
fn the_horizon_propagation_never_hides_a_visible_cell_on_the_real_dems() {
    // Its horizon estimate is a maximum of R3's own crossings of each cell's segment, so it is a
    // lower bound: a hidden answer is exact, only a visible one can be wrong.
    for name in ["bci_bei_elev_5m", "volcano_maungawhau_10m", "jacksboro_tm_90m_330x330"] {
        let t = dem(name);
        let g = *t.geometry();
        let (mut r3, mut h) = (ReferenceR3::new(), ProductionViewshed::new());
        let (mut n, mut same, mut visible_wrongly) = (0, 0, 0);
        for p in observers(&g, 10, 3) {
            let req = full(SightOrigin::standing_at(&t, &p, 1.5).expect("observer"), &t);
            let a = run(&mut r3, &t, &req);
            let b = run(&mut h, &t, &req);
            assert!(h.stats().propagated > 0, "{name}: the propagation ran");
            let (hidden_wrongly, v) = one_sided_misses(&a, &b);
            assert_eq!(hidden_wrongly, 0, "{name}: visible cells answered hidden");
            visible_wrongly += v;
            let (nn, ss) = agreement(&a, &b);
            n += nn;
            same += ss;
        }
        eprintln!(
            "{name}: horizon propagation {:.3} % of {n} cells agree with R3 ({visible_wrongly} hidden cells answered visible)",
            100.0 * same as f64 / n as f64
        );
        assert_eq!(n - same, visible_wrongly, "{name}: every disagreement is a hidden cell answered visible");
        assert!(same as f64 >= 0.999 * n as f64, "{name}: {same} of {n} agree");
    }
}

/// Reads a peer viewshed (raw u8 over the volcano).
fn peer(name: &str) -> Vec<u8> {
    std::fs::read(data_dir().join("peers").join(name)).expect("peer viewshed reads")
}

#[test]
fn r3_and_sweep_agree_with_grass_and_gdal_on_the_volcano() {
    let t = dem("volcano_maungawhau_10m");
    // observers from peers/README.md (map x, y); 1.5 m mast, target height 0, unlimited range
    let observers = [("V1", 275.0, 295.0), ("V2", 305.0, 195.0), ("V3", 105.0, 665.0)];
    for v in &mut both() {
        for (id, x, y) in observers {
            let o = SightOrigin::standing_at(&t, &Point2::new(x, y), 1.5).expect("observer");
            let out = run(v.as_mut(), &t, &full(o, &t));
            for tool in ["grass", "gdal310"] {
                let other = peer(&format!("volcano_{id}_{tool}.u8"));
                assert_eq!(other.len(), out.len());
                let (n, same) = agreement(&other, &out);
                let pct = 100.0 * same as f64 / n as f64;
                eprintln!("volcano {id}: covrank {} vs {tool}: {pct:.2} % of {n} cells agree", v.name());
                assert!(pct >= 99.0, "{}: {id} vs {tool} agree on only {pct:.2} %", v.name());
            }
        }
    }
}

/// A random terrain: a few Gaussian hills and pits on a tilted plane plus noise, with optional holes.
fn random_terrain(rows: usize, cols: usize, seed: u64, rough: f32, holes: bool) -> Grid<f32> {
    let mut s = seed | 1;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f32 / (1u64 << 53) as f32
    };
    let bumps: Vec<(f32, f32, f32, f32)> = (0..6)
        .map(|_| (next() * rows as f32, next() * cols as f32, (next() - 0.4) * 8.0, 1.0 + next() * 6.0))
        .collect();
    let (tr, tc) = (next() - 0.5, next() - 0.5);
    let noise: Vec<f32> = (0..rows * cols).map(|_| (next() - 0.5) * rough).collect();
    let hole: Vec<bool> = (0..rows * cols).map(|_| holes && next() < 0.03).collect();
    terrain(rows, cols, |r, c| {
        let i = r * cols + c;
        if hole[i] {
            return f32::NAN;
        }
        let mut h = tr * r as f32 + tc * c as f32 + noise[i];
        for &(br, bc, a, w) in &bumps {
            let d2 = (r as f32 - br).powi(2) + (c as f32 - bc).powi(2);
            h += a * (-d2 / (w * w)).exp();
        }
        h
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn sweep_matches_r3_on_random_terrain(
        rows in 3usize..48, cols in 3usize..48, seed in any::<u64>(), rough in 0.0f32..2.0, holes in any::<bool>(),
        fr in 0.0f64..1.0, fc in 0.0f64..1.0, mast in 0.0f64..3.0, target in 0.0f64..1.0,
        range in prop_oneof![Just(f64::INFINITY), 0.0f64..40.0],
        win in (0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0),
    ) {
        let t = random_terrain(rows, cols, seed, rough, holes);
        let g = *t.geometry();
        let p = Point2::new(fc * cols as f64, rows as f64 * (1.0 - fr));
        let Ok(origin) = SightOrigin::standing_at(&t, &p, mast) else {
            // outside (the far edge) or on a hole: refused, which is the contract
            prop_assert!(g.cell_of(&p).is_none_or(|(r, c)| t.at(r, c).is_nan()));
            return Ok(());
        };
        let r0 = (win.0 * rows as f64) as usize;
        let c0 = (win.1 * cols as f64) as usize;
        let window = CellWindow {
            row0: r0, col0: c0,
            rows: 1 + ((rows - r0 - 1) as f64 * win.2) as usize,
            cols: 1 + ((cols - c0 - 1) as f64 * win.3) as usize,
        };
        let req = ViewshedRequest { origin, target_height: target, max_distance_cells: range, window };
        let a = run(&mut ReferenceR3::new(), &t, &req);
        let b = run(&mut ProductionViewshed::new(), &t, &req);
        // Beyond and unknown cells are exact by construction
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            let (r, c) = (window.row0 + i / window.cols, window.col0 + i % window.cols);
            if *x == 2 || *y == 2 || t.at(r, c).is_nan() {
                prop_assert_eq!(x, y);
            }
        }
        let (n, same) = agreement(&a, &b);
        prop_assert!(n - same <= 1 + n / 50, "{} of {} cells differ", n - same, n);
    }

    #[test]
    fn sweep_equals_r3_on_random_planes(
        rows in 2usize..40, cols in 2usize..40, a in -2.0f32..2.0, b in -2.0f32..2.0,
        fr in 0.0f64..1.0, fc in 0.0f64..1.0, mast in 0.0f64..3.0,
    ) {
        let (a, b) = on_a_plane((rows, cols), (a, b), (fr, fc), mast, &mut ProductionViewshed::new());
        prop_assert_eq!(a, b);
    }
}

#[test]
fn thin_grids_and_extreme_observers_work_in_both() {
    for (rows, cols) in [(1, 1), (1, 7), (9, 1), (2, 2), (3, 40)] {
        let t = terrain(rows, cols, |r, c| ((r * 31 + c * 17) % 7) as f32 * 0.5);
        let edge = |n: usize| [-0.5, -0.5 + 1e-12, 0.0, n as f64 * 0.5 - 0.5, n as f64 - 0.5 - 1e-9];
        for row in edge(rows) {
            for col in edge(cols) {
                let origin = SightOrigin { row, col, z: 2.0 };
                for range in [0.0, 1.0, f64::INFINITY] {
                    let req = ViewshedRequest { max_distance_cells: range, ..full(origin, &t) };
                    let a = run(&mut ReferenceR3::new(), &t, &req);
                    let b = run(&mut ProductionViewshed::new(), &t, &req);
                    assert_eq!(a, b, "{rows} x {cols} from ({row}, {col}) range {range}");
                }
            }
        }
    }
}

proptest! {
    // Boxes large enough for the production path proper (the horizon propagation; smaller boxes go
    // to the ray sweep, which the properties above cover).
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    #[test]
    fn the_horizon_propagation_equals_r3_on_large_planes(
        rows in 49usize..90, cols in 49usize..90, a in -2.0f32..2.0, b in -2.0f32..2.0,
        fr in 0.0f64..1.0, fc in 0.0f64..1.0, mast in 0.0f64..3.0,
    ) {
        let mut h = ProductionViewshed::new();
        let (a, b) = on_a_plane((rows, cols), (a, b), (fr, fc), mast, &mut h);
        prop_assert!(h.stats().propagated > 0, "the propagation ran");
        prop_assert_eq!(a, b);
    }

    #[test]
    fn the_horizon_propagation_matches_r3_on_large_random_terrain(
        rows in 49usize..90, cols in 49usize..90, seed in any::<u64>(), rough in 0.0f32..1.0, holes in any::<bool>(),
        fr in 0.0f64..1.0, fc in 0.0f64..1.0, mast in 0.0f64..3.0, target in 0.0f64..1.0,
    ) {
        let t = random_terrain(rows, cols, seed, rough, holes);
        let p = Point2::new(fc * cols as f64, rows as f64 * (1.0 - fr));
        let Ok(origin) = SightOrigin::standing_at(&t, &p, mast) else {
            return Ok(());
        };
        let req = ViewshedRequest { target_height: target, ..full(origin, &t) };
        let a = run(&mut ReferenceR3::new(), &t, &req);
        let mut h = ProductionViewshed::new();
        let b = run(&mut h, &t, &req);
        prop_assert!(h.stats().propagated > 0, "the propagation ran");
        let (n, same) = agreement(&a, &b);
        // Bumps, a tilt and white noise of up to 1 m per 1 m cell under a mast of a few
        // decimetres are far rougher than the DEMs (where the agreement is above 99.9 %): a
        // cell's ridge is then often none of its neighbours'. A bound that still catches a broken
        // propagation (wrong neighbours or order give tens of per cent).
        prop_assert!(n - same <= 1 + n / 8, "{} of {} cells differ", n - same, n);
        // The estimate is a maximum of R3's own crossings: every hidden answer is exact.
        prop_assert_eq!(one_sided_misses(&a, &b).0, 0, "visible cells answered hidden");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    /// Any window (the eye inside it or not, as an overlay block of a narrow instrument) and any
    /// range: every cell of the window gets an answer, Beyond exactly where R3 says so, hidden
    /// answers exact, and the propagation still agrees with R3 on nearly every cell.
    #[test]
    fn the_horizon_propagation_answers_every_cell_of_any_window(
        rows in 60usize..110, cols in 60usize..110, seed in any::<u64>(), rough in 0.0f32..0.3,
        fr in 0.0f64..1.0, fc in 0.0f64..1.0, mast in 0.5f64..3.0, range in 30.0f64..150.0,
        w0 in 0.0f64..1.0, w1 in 0.0f64..1.0, h0 in 0.0f64..1.0, h1 in 0.0f64..1.0,
    ) {
        let t = random_terrain(rows, cols, seed, rough, false);
        let p = Point2::new(fc * cols as f64, rows as f64 * (1.0 - fr));
        let Ok(origin) = SightOrigin::standing_at(&t, &p, mast) else {
            return Ok(());
        };
        let (r_a, r_b) = ((h0 * rows as f64) as usize, (h1 * rows as f64) as usize);
        let (c_a, c_b) = ((w0 * cols as f64) as usize, (w1 * cols as f64) as usize);
        let (row0, row1) = (r_a.min(r_b), r_a.max(r_b).min(rows - 1));
        let (col0, col1) = (c_a.min(c_b), c_a.max(c_b).min(cols - 1));
        let window = CellWindow { row0, col0, rows: row1 - row0 + 1, cols: col1 - col0 + 1 };
        let req = ViewshedRequest { origin, target_height: 0.0, max_distance_cells: range, window };
        let a = run(&mut ReferenceR3::new(), &t, &req);
        let mut h = ProductionViewshed::new();
        let b = run(&mut h, &t, &req);
        for (x, y) in a.iter().zip(&b) {
            prop_assert!(*y <= Visibility::Beyond.code(), "a cell left unanswered ({})", y);
            prop_assert_eq!(*x == Visibility::Beyond.code(), *y == Visibility::Beyond.code());
        }
        prop_assert_eq!(one_sided_misses(&a, &b).0, 0, "visible cells answered hidden");
        let (n, same) = agreement(&a, &b);
        prop_assert!(n - same <= 1 + n / 20, "{} of {} cells differ", n - same, n);
    }
}

#[test]
fn a_large_bowl_is_seen_entirely_by_the_horizon_propagation() {
    let bowl = terrain(81, 85, |r, c| 0.05 * ((r as f32 - 40.0).powi(2) + (c as f32 - 42.0).powi(2)));
    let mut h = ProductionViewshed::new();
    for (r, c) in [(40, 42), (5, 9), (70, 80), (0, 84)] {
        let out = run(&mut h, &bowl, &full(eye(&bowl, r, c, 1.5), &bowl));
        assert!(h.stats().propagated > 0);
        let hidden = out.iter().filter(|&&x| x != Visibility::Visible.code()).count();
        assert_eq!(hidden, 0, "{hidden} hidden cells in a bowl seen from ({r}, {c})");
    }
}

/// The production viewshed on two threads and on one.
fn threaded_and_serial(
    t: &Grid<f32>,
    req: &ViewshedRequest,
) -> (Vec<u8>, Vec<u8>, horizon::HorizonStats, horizon::HorizonStats) {
    let mut two = ProductionViewshed::with_threads(crate::engine::Threads::count(2));
    let mut one = ProductionViewshed::new();
    let (a, b) = (run(&mut two, t, req), run(&mut one, t, req));
    (a, b, two.stats(), one.stats())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    /// The sectors of a threaded viewshed answer every cell as the whole box does: the same
    /// codes to the cell, the same cells propagated.
    #[test]
    fn sectors_answer_as_the_whole_box(
        rows in 100usize..220, cols in 100usize..220, seed in any::<u64>(), rough in 0.0f32..0.5,
        fr in 0.0f64..1.0, fc in 0.0f64..1.0, mast in 0.0f64..3.0, target in 0.0f64..1.0,
        range in prop_oneof![Just(f64::INFINITY), 40.0f64..200.0], w0 in 0.0f64..0.3, w1 in 0.7f64..1.0,
    ) {
        let t = random_terrain(rows, cols, seed, rough, seed % 4 == 0);
        let p = Point2::new(fc * cols as f64, rows as f64 * (1.0 - fr));
        let Ok(origin) = SightOrigin::standing_at(&t, &p, mast) else {
            return Ok(());
        };
        let (row0, col0) = ((w0 * rows as f64) as usize, (w0 * cols as f64) as usize);
        let (row1, col1) = (((w1 * rows as f64) as usize).min(rows - 1), ((w1 * cols as f64) as usize).min(cols - 1));
        let window = CellWindow { row0, col0, rows: row1 - row0 + 1, cols: col1 - col0 + 1 };
        let req = ViewshedRequest { origin, target_height: target, max_distance_cells: range, window };
        let (a, b, sa, sb) = threaded_and_serial(&t, &req);
        prop_assert_eq!(a, b);
        prop_assert_eq!(sa.cells, sb.cells);
    }
}

#[test]
fn sectors_answer_as_the_whole_box_on_the_real_dems() {
    let mut split = 0;
    for name in ["bci_bei_elev_5m", "volcano_maungawhau_10m", "jacksboro_tm_90m_330x330"] {
        let t = dem(name);
        let g = *t.geometry();
        for (i, p) in observers(&g, 6, 11).into_iter().enumerate() {
            let Ok(o) = SightOrigin::standing_at(&t, &p, 1.5) else { continue };
            let radius = if i % 2 == 0 { 100.0 } else { f64::INFINITY };
            let window = if radius.is_finite() {
                g.window_within(&p, radius * g.cell_size).expect("cells in range")
            } else {
                g.full_window()
            };
            let req = ViewshedRequest { origin: o, target_height: 0.0, max_distance_cells: radius, window };
            let (a, b, sa, sb) = threaded_and_serial(&t, &req);
            assert!(
                a == b,
                "{name}: observer {i} differs on {} cells",
                a.iter().zip(&b).filter(|(x, y)| x != y).count()
            );
            assert_eq!(sa.cells, sb.cells, "{name}: observer {i}");
            split += usize::from(horizon::sector_windows(&t, &req).is_some());
        }
    }
    // (every box here propagates, and every eye lies inside its window)
    assert_eq!(split, 18, "only {split} of 18 requests ran as sectors");
}
