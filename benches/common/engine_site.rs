//! The engine benchmarks' site, shared by `benches/engine.rs` and `examples/engine_events.rs`:
//! rolling terrain, observations at the same overlap density at every count.

use std::time::{Duration, Instant};

use covrank_component::engine::instrument::Instrument;
use covrank_component::engine::{
    CoverageEngine, EngineConfig, Event, Grid, GridGeometry, ObsState, ObservationSpec, Point2,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Site area per observation, m^2 (navcam r2 = 9 m: each cell lies in ~6 ranges).
pub const AREA_PER_OBS: f64 = 40.0;

pub fn terrain(side_m: f64, cell: f64, seed: u64) -> Grid<f32> {
    let n = (side_m / cell).ceil() as usize;
    let g = GridGeometry::new(n, n, cell, 0.0, n as f64 * cell).expect("valid geometry");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Rolling terrain with a ~10 m wavelength plus rough noise: real occlusion, no NaN.
    let (a, b): (f64, f64) = (rng.random(), rng.random());
    let mut data = Vec::with_capacity(g.len());
    for r in 0..n {
        for c in 0..n {
            let p = g.cell_center(r, c);
            let z = 0.8 * (p.x / 12.0 * std::f64::consts::TAU + a * 6.0).sin() * (p.y / 9.0 + b * 6.0).cos()
                + 0.1 * rng.random::<f64>();
            data.push(z as f32);
        }
    }
    Grid::from_vec(g, data).expect("sized")
}

pub struct Site {
    pub engine: CoverageEngine,
    /// ids of the requested observations, and of the pending ones
    pub requested: Vec<u32>,
    pub pending: Vec<u32>,
    /// time taken to add (and plan) them
    pub setup: Duration,
}

/// Observations lie uniformly in a square of n x AREA_PER_OBS; the grid adds a margin of r2
/// around it so that no block is clipped (clipping would make small sites cheaper).
pub fn site(n: usize, cell: f64) -> Site {
    let side = (n as f64 * AREA_PER_OBS).sqrt();
    let margin = Instrument::navcam().max_range();
    let t = terrain(side + 2.0 * margin, cell, n as u64);
    let p = Grid::filled(*t.geometry(), 1.0f32);
    let mut engine = CoverageEngine::new(t, p, vec![Instrument::navcam()], EngineConfig::default()).expect("engine");
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let start = Instant::now();
    for id in 0..n as u32 {
        let position = Point2::new(margin + rng.random::<f64>() * side, margin + rng.random::<f64>() * side);
        let spec = ObservationSpec { id, instrument: 0, position, azimuth_deg: 0.0, cost: 1.0 };
        engine.apply(&Event::Add(spec)).expect("add");
        // 30 % planned, a tenth of those executed.
        let u: f64 = rng.random();
        if u < 0.3 {
            engine.apply(&Event::Schedule(id)).expect("schedule");
            if u < 0.03 {
                for e in [Event::Commit(id), Event::Execute(id)] {
                    engine.apply(&e).expect("lifecycle");
                }
            }
        }
    }
    let setup = start.elapsed();
    let all = engine.observations();
    let of = |s: ObsState| all.iter().filter(|(_, st)| *st == s).map(|(o, _)| o.id).collect::<Vec<_>>();
    let requested = of(ObsState::Requested);
    let pending = of(ObsState::Pending);
    Site { engine, requested, pending, setup }
}
