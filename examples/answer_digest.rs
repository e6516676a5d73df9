#![allow(clippy::print_stdout, reason = "a report: the digest lines are its output")]
//! A digest of a few hundred answers, to show that a change of the code leaves every answer
//! bit-identical: `cargo run --release --example answer_digest` prints one line per group (the
//! viewsheds of each algorithm on each terrain, and the engine states along seeded event
//! sequences) with its count and a hash of everything it answered. Two builds whose lines are
//! equal gave the same answers to the bit.

use std::hash::{DefaultHasher, Hash, Hasher};
use std::path::Path;

use covrank_component::engine::instrument::Instrument;
use covrank_component::engine::terrain::{SyntheticSite, read_raw_f32, shrink_lengths};
use covrank_component::engine::visibility::{
    ProductionViewshed, RayViewshed, ReferenceR3, SightOrigin, Viewshed, ViewshedRequest,
};
use covrank_component::engine::{
    CellWindow, CoverageEngine, EngineConfig, Event, Grid, GridGeometry, GridPatch, ObservationSpec, Point2, RankBy,
    ShedMode,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn data(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// Rolling terrain with rough noise and a few unknown (NaN) posts.
fn rough(n: usize, cell: f64, seed: u64) -> Grid<f32> {
    let g = GridGeometry::new(n, n, cell, 0.0, n as f64 * cell).expect("valid geometry");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let data = (0..g.len())
        .map(|i| {
            let (r, c) = ((i / n) as f64, (i % n) as f64);
            let z = 2.0 * (c / 9.0).sin() * (r / 7.0).cos() + 0.6 * rng.random::<f64>();
            if rng.random::<f64>() < 0.002 { f32::NAN } else { z as f32 }
        })
        .collect();
    Grid::from_vec(g, data).expect("sized")
}

fn viewsheds(name: &str, t: &Grid<f32>, requests: usize, seed: u64) {
    let g = *t.geometry();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut algos: Vec<Box<dyn Viewshed>> =
        vec![Box::new(ReferenceR3::new()), Box::new(RayViewshed::new()), Box::new(ProductionViewshed::new())];
    let mut hashes: Vec<DefaultHasher> = algos.iter().map(|_| DefaultHasher::new()).collect();
    let mut asked = 0usize;
    while asked < requests {
        let p = Point2::new(
            g.origin_x + rng.random::<f64>() * g.cols as f64 * g.cell_size,
            g.origin_y - rng.random::<f64>() * g.rows as f64 * g.cell_size,
        );
        let eye = [0.0, 0.3, 1.5, 12.0][rng.random_range(0..4)];
        let Ok(origin) = SightOrigin::standing_at(t, &p, eye) else { continue };
        let radius_cells = [10.0, 30.0, 64.0, 140.0][rng.random_range(0..4)];
        let max_distance_cells = if rng.random::<f64>() < 0.1 { f64::INFINITY } else { radius_cells };
        let Some(window) = g.window_within(&p, radius_cells * g.cell_size) else { continue };
        // sometimes a window off the observer's (a block clipped or shifted)
        let window = if rng.random::<f64>() < 0.2 && window.rows > 4 && window.cols > 4 {
            CellWindow { row0: window.row0 + 2, col0: window.col0 + 1, rows: window.rows - 3, cols: window.cols - 4 }
        } else {
            window
        };
        let target_height = [0.0, 0.0, 0.5][rng.random_range(0..3)];
        let req = ViewshedRequest { origin, target_height, max_distance_cells, window };
        for (v, h) in algos.iter_mut().zip(&mut hashes) {
            let mut out = vec![0u8; window.len()];
            v.compute(t, &req, &mut out).expect("valid request");
            out.hash(h);
        }
        asked += 1;
    }
    for (v, h) in algos.iter().zip(&hashes) {
        println!("viewshed {name:<22} {:<6} {asked:>4} requests  {:016x}", v.name(), h.finish());
    }
}

fn hash_engine(e: &CoverageEngine, h: &mut DefaultHasher) {
    let s = e.snapshot();
    for g in [&s.executed, &s.pending] {
        for v in g.data() {
            v.to_bits().hash(h);
        }
    }
    s.executed_score.to_bits().hash(h);
    s.pending_score.to_bits().hash(h);
    for (spec, state, c, ov) in &s.observations {
        spec.id.hash(h);
        (*state as u8).hash(h);
        c.to_bits().hash(h);
        for v in &ov.value {
            v.to_bits().hash(h);
        }
    }
    for r in s.requested.iter().chain(&s.pending_ranking) {
        r.id.hash(h);
        r.contribution.to_bits().hash(h);
    }
    e.upper_bound(5).to_bits().hash(h);
}

fn engine_run(config: EngineConfig, seed: u64, events: usize) {
    let t = rough(96, 0.5, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let priority =
        Grid::from_vec(*t.geometry(), (0..t.geometry().len()).map(|_| rng.random::<f32>()).collect::<Vec<f32>>())
            .expect("sized");
    let instruments = vec![Instrument::navcam(), Instrument::pancam()];
    let mut e = CoverageEngine::new(t, priority, instruments, config).expect("engine");
    let mut h = DefaultHasher::new();
    let (mut ok, mut refused) = (0usize, 0usize);
    let mut next_id = 0u32;
    for step in 0..events {
        let ids: Vec<u32> = e.observations().iter().map(|(s, _)| s.id).collect();
        let pick = |rng: &mut ChaCha8Rng| if ids.is_empty() { 0 } else { ids[rng.random_range(0..ids.len())] };
        let ev = match rng.random_range(0..20) {
            0..=6 => {
                next_id += 1;
                Event::Add(ObservationSpec {
                    id: next_id,
                    instrument: rng.random_range(0..2),
                    position: Point2::new(rng.random::<f64>() * 48.0, rng.random::<f64>() * 48.0),
                    azimuth_deg: rng.random::<f64>() * 360.0,
                    cost: 0.5 + rng.random::<f64>(),
                })
            }
            7..=9 => Event::Schedule(pick(&mut rng)),
            10 => Event::Unschedule(pick(&mut rng)),
            11 => Event::Commit(pick(&mut rng)),
            12 => Event::Execute(pick(&mut rng)),
            13 => Event::Rescind(pick(&mut rng)),
            14 => Event::Withdraw(pick(&mut rng)),
            15..=16 => {
                let window = CellWindow {
                    row0: rng.random_range(0..90),
                    col0: rng.random_range(0..90),
                    rows: rng.random_range(1..6),
                    cols: rng.random_range(1..6),
                };
                Event::TerrainPatch(GridPatch {
                    window,
                    values: (0..window.len()).map(|_| rng.random::<f32>() * 3.0).collect(),
                })
            }
            17 => {
                let window = CellWindow {
                    row0: rng.random_range(0..80),
                    col0: rng.random_range(0..80),
                    rows: rng.random_range(1..16),
                    cols: rng.random_range(1..16),
                };
                Event::PriorityPatch(GridPatch { window, values: (0..window.len()).map(|_| rng.random()).collect() })
            }
            _ => {
                e.suggest_add().hash(&mut h);
                e.suggest_shed().hash(&mut h);
                continue;
            }
        };
        match e.apply(&ev) {
            Ok(()) => ok += 1,
            Err(err) => {
                refused += 1;
                (err.kind().code(), err.field()).hash(&mut h);
            }
        }
        if step % 10 == 0 {
            hash_engine(&e, &mut h);
        }
    }
    hash_engine(&e, &mut h);
    println!(
        "engine {:<14} {:<13} seed {seed}  {ok:>4} applied {refused:>4} refused  {:016x}",
        format!("{:?}", config.shed_mode),
        config.rank_by.name(),
        h.finish()
    );
}

fn main() {
    let jacksboro = read_raw_f32(&data("jacksboro_tm_90m_330x330.f32")).expect("jacksboro DEM");
    viewsheds("jacksboro", &jacksboro, 60, 1);
    viewsheds("jacksboro-rover-scale", &shrink_lengths(&jacksboro, 180.0).expect("rover scale"), 60, 2);
    let craters = SyntheticSite::parse("synthetic:craters?seed=7&size=384&cell=0.5").expect("spec").generate();
    viewsheds("craters", &craters, 80, 3);
    viewsheds("rough", &rough(200, 0.25, 4), 80, 4);
    for (shed_mode, rank_by) in [
        (ShedMode::Contribution, RankBy::Contribution),
        (ShedMode::Contribution, RankBy::PerUnitCost),
        (ShedMode::RemovalLoss, RankBy::Contribution),
    ] {
        for seed in [11, 12] {
            let config = EngineConfig { shed_mode, rank_by, seed };
            engine_run(config, seed, 400);
        }
    }
}
