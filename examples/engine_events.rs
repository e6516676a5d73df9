//! Schedule events on the site of `benches/engine.rs` (`engine/cell_*/event_schedule/N`: the same
//! terrain, density, states and event order), for profilers that need a plain binary:
//! `target/release/examples/engine_events <n> <cell_m> <pairs>` runs `pairs` schedule +
//! unschedule pairs and prints the median schedule time and the engine's work counters. Under
//! `valgrind --tool=callgrind --cache-sim=yes --toggle-collect='*engine_events::timed_schedule*'`
//! only the schedule events are counted (the set-up and the untimed unschedule are not), so
//! the per-function cache misses of one event at n = 100 and n = 10 000 compare directly.

use std::hint::black_box;
use std::time::Instant;

use covrank_component::engine::instrument::Instrument;
use covrank_component::engine::{
    CoverageEngine, EngineConfig, Event, Grid, GridGeometry, ObsState, ObservationSpec, Point2,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Site area per observation, m^2 (as in the bench).
const AREA_PER_OBS: f64 = 40.0;

/// The bench's terrain (same formula and seed).
fn terrain(side_m: f64, cell: f64, seed: u64) -> Grid<f32> {
    let n = (side_m / cell).ceil() as usize;
    let g = GridGeometry::new(n, n, cell, 0.0, n as f64 * cell).expect("valid geometry");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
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

/// The bench's site: n observations uniform over n x 40 m^2 plus an r2 margin, 30 % planned, 3 %
/// executed; returns the engine and the requested ids.
fn site(n: usize, cell: f64) -> (CoverageEngine, Vec<u32>) {
    let side = (n as f64 * AREA_PER_OBS).sqrt();
    let margin = Instrument::navcam().max_range();
    let t = terrain(side + 2.0 * margin, cell, n as u64);
    let p = Grid::filled(*t.geometry(), 1.0f32);
    let mut engine = CoverageEngine::new(t, p, vec![Instrument::navcam()], EngineConfig::default()).expect("engine");
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    for id in 0..n as u32 {
        let position = Point2::new(margin + rng.random::<f64>() * side, margin + rng.random::<f64>() * side);
        let spec = ObservationSpec { id, instrument: 0, position, azimuth_deg: 0.0, cost: 1.0 };
        engine.apply(&Event::Add(spec)).expect("add");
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
    let requested =
        engine.observations().iter().filter(|(_, s)| *s == ObsState::Requested).map(|(o, _)| o.id).collect();
    (engine, requested)
}

/// One schedule event (a separate function so that callgrind can collect inside it only).
#[inline(never)]
fn timed_schedule(engine: &mut CoverageEngine, id: u32) {
    engine.apply(&Event::Schedule(black_box(id))).expect("schedule");
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 4 {
        eprintln!("usage: engine_events <n> <cell_m> <pairs>");
        std::process::exit(2);
    }
    let n: usize = args[1].parse().expect("n");
    let cell: f64 = args[2].parse().expect("cell");
    let pairs: usize = args[3].parse().expect("pairs");
    let (mut engine, requested) = site(n, cell);
    let before = engine.work();
    let mut times = Vec::with_capacity(pairs);
    let mut k = 0usize;
    for _ in 0..pairs {
        let id = requested[k % requested.len()];
        k += 7;
        let t = Instant::now();
        timed_schedule(&mut engine, id);
        times.push(t.elapsed().as_secs_f64());
        engine.apply(&Event::Unschedule(id)).expect("unschedule");
    }
    let after = engine.work();
    times.sort_by(f64::total_cmp);
    let median = times.get(times.len() / 2).copied().unwrap_or(0.0);
    eprintln!(
        "n={n} cell={cell} pairs={pairs}: schedule median {:.2} us; per pair {:.1} full + {:.1} delta re-scores, {:.0} cells",
        median * 1e6,
        (after.full_rescores - before.full_rescores) as f64 / pairs.max(1) as f64,
        (after.delta_rescores - before.delta_rescores) as f64 / pairs.max(1) as f64,
        (after.cells - before.cells) as f64 / pairs.max(1) as f64
    );
}
