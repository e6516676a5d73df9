//! Fig. 11 (a): the median time to initialise one overlay and to compute one contribution at
//! every resolution, and the timing loop every measurement of the experiment uses.

use std::hint::black_box;
use std::time::{Duration, Instant};

use covrank_component::engine::coverage::{contribution, max_into};
use covrank_component::engine::instrument::Instrument;
use covrank_component::engine::overlay::{Overlay, OverlayBuilder};
use covrank_component::engine::visibility::{ProductionViewshed, SightOrigin, Viewshed, ViewshedRequest};
use covrank_component::engine::{Grid, Point2};
use indicatif::ProgressBar;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::plan::{Plan, Site};
use super::stats;

/// The median time per call of `f`, in seconds, and the number of samples. Each sample times a
/// batch of calls long enough (>= 20 us) for the clock's resolution not to matter; samples are
/// taken until both `min_samples` and `budget` are reached. `f(i)` gets a running call index.
pub(super) fn measure(budget: Duration, min_samples: usize, mut f: impl FnMut(usize)) -> (f64, usize) {
    let mut calls = 0usize;
    let t = Instant::now();
    f(calls);
    calls += 1;
    let once = t.elapsed().as_secs_f64().max(1e-9);
    let batch = ((20e-6 / once).ceil() as usize).clamp(1, 1_000_000);
    let start = Instant::now();
    let mut samples = Vec::new();
    while samples.len() < min_samples || (start.elapsed() < budget && samples.len() < 100_000) {
        let t = Instant::now();
        for _ in 0..batch {
            f(calls);
            calls += 1;
        }
        samples.push(t.elapsed().as_secs_f64() / batch as f64);
    }
    (stats::median(&samples), samples.len())
}

#[derive(Debug, Clone)]
pub(super) struct RowA {
    pub(super) k: usize,
    pub(super) instrument: String,
    pub(super) block_cells: f64,
    pub(super) init_s: f64,
    pub(super) contribution_s: f64,
    pub(super) init_samples: usize,
    pub(super) contribution_samples: usize,
    /// share of the in-range cells the sweep answered with the exact O(n) R3 test
    pub(super) exact_fraction: f64,
}

/// The share of in-range cells that the sweep viewshed answers with its exact R3 fallback, over
/// the overlays of `ins` at `positions` (it explains how overlay time grows with the radius).
pub(super) fn exact_fraction(terrain: &Grid<f32>, ins: &Instrument, positions: &[(Point2, f64)]) -> f64 {
    let mut v = ProductionViewshed::new();
    let g = *terrain.geometry();
    let (mut exact, mut cells) = (0usize, 0usize);
    for (p, _) in positions {
        let window = Overlay::block(&g, p, ins.max_range());
        let Ok(origin) = SightOrigin::standing_at(terrain, p, ins.mast_height) else { continue };
        let req = ViewshedRequest {
            origin,
            target_height: ins.target_height,
            max_distance_cells: ins.max_range() / g.cell_size,
            window,
        };
        let mut out = vec![0u8; window.len()];
        if v.compute(terrain, &req, &mut out).is_ok() {
            exact += v.stats().exact;
            cells += v.stats().cells;
        }
    }
    if cells == 0 { 0.0 } else { exact as f64 / cells as f64 }
}

/// Positions near the centre (within an eighth of the side), so that no block is clipped on the
/// full site.
pub(super) fn central_positions(plan: &Plan, n: usize, rng: &mut ChaCha8Rng) -> Vec<(Point2, f64)> {
    let (c, h) = (plan.side_m() / 2.0, plan.side_m() / 8.0);
    (0..n)
        .map(|_| {
            let p = Point2::new(c + rng.random_range(-h..h), c + rng.random_range(-h..h));
            (p, rng.random_range(0.0..360.0))
        })
        .collect()
}

pub(super) fn fig11a(plan: &Plan, site: &Site, bar: &ProgressBar) -> Vec<RowA> {
    let mut rng = ChaCha8Rng::seed_from_u64(plan.seed ^ 0xA11A);
    let positions = central_positions(plan, plan.positions, &mut rng);
    // M: the coverage of six Navcam panoramas around the centre
    let cover = central_positions(plan, 6, &mut rng);
    let mut rows = Vec::new();
    for (k, terrain) in &site.grids {
        let g = *terrain.geometry();
        let priority = Grid::filled(g, 1.0f32);
        let mut builder = OverlayBuilder::new(ProductionViewshed::new());
        let mut m = Grid::filled(g, 0.0f32);
        for (p, az) in &cover {
            let ov = builder.compute(terrain, &priority, &Instrument::navcam(), p, *az);
            max_into(&mut m, &ov);
        }
        for ins in [Instrument::navcam(), Instrument::pancam()] {
            let (init_s, init_samples) = measure(plan.budget, plan.min_samples, |i| {
                let (p, az) = &positions[i % positions.len()];
                black_box(builder.compute(terrain, &priority, &ins, p, *az));
            });
            let overlays: Vec<Overlay> =
                positions.iter().map(|(p, az)| builder.compute(terrain, &priority, &ins, p, *az)).collect();
            let (contribution_s, contribution_samples) = measure(plan.budget, plan.min_samples, |i| {
                black_box(contribution(&overlays[i % overlays.len()], &m));
            });
            let block_cells = overlays.iter().map(|o| o.window.len() as f64).sum::<f64>() / overlays.len() as f64;
            rows.push(RowA {
                k: *k,
                instrument: ins.name.clone(),
                block_cells,
                init_s,
                contribution_s,
                init_samples,
                contribution_samples,
                exact_fraction: exact_fraction(terrain, &ins, &positions),
            });
            bar.inc(1);
        }
    }
    rows
}
