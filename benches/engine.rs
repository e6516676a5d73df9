//! Engine kernels (criterion): overlay initialisation, one contribution, a full ranking, the
//! service's read-out of the top 32 after an event and one incremental event (schedule,
//! unschedule, terrain patch) at 100, 1 000 and 10 000 observations with the SAME overlap
//! density (the site grows with the count), at several resolutions; and the engine's build (10 000 observations' overlays and contributions on a
//! 2048^2 site, `apply_batch`) on 1 and 2 threads. `cargo bench --bench engine`; the Engine
//! section of BENCHMARKS.md reports a run.

use std::hint::black_box;
use std::time::{Duration, Instant};

use covrank_component::engine::coverage::contribution;
use covrank_component::engine::instrument::Instrument;
use covrank_component::engine::overlay::OverlayBuilder;
use covrank_component::engine::terrain::synthetic::SyntheticSite;
use covrank_component::engine::visibility::ProductionViewshed;
use covrank_component::engine::{
    CellWindow, CoverageEngine, EngineConfig, Event, Grid, GridPatch, ObservationSpec, Point2, Threads,
};
use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};

mod common;
use common::engine_site::{site, terrain};

fn cfg() -> Criterion {
    Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_millis(1200))
        .configure_from_args()
}

fn kernels(c: &mut Criterion) {
    let counts: &[usize] = &[100, 1_000, 10_000];
    for &cell in &[1.0, 0.5] {
        // One overlay (viewshed over the block + quality, fov, priority): independent of n.
        {
            let s = site(100, cell);
            let e = &s.engine;
            let mut b = OverlayBuilder::new(ProductionViewshed::new());
            let ins = &e.instruments()[0];
            let pos = e.observation(s.requested[0]).expect("exists").position;
            c.benchmark_group(format!("engine/overlay_init/cell_{cell}")).bench_function("one_overlay", |bch| {
                bch.iter(|| black_box(b.compute(e.terrain(), e.priority(), ins, black_box(&pos), 0.0)))
            });
        }
        let mut group = c.benchmark_group(format!("engine/cell_{cell}"));
        for &n in counts {
            let mut s = site(n, cell);
            eprintln!(
                "setup n={n} cell={cell}: {} x {} grid, {:.3} s to add {n} observations ({:.1} us each)",
                s.engine.geometry().rows,
                s.engine.geometry().cols,
                s.setup.as_secs_f64(),
                s.setup.as_secs_f64() * 1e6 / n as f64
            );
            // Work per schedule event (deterministic, unlike time): constant at constant density.
            let before = s.engine.work();
            let events = 200usize;
            for i in 0..events {
                let id = s.requested[(i * 7) % s.requested.len()];
                s.engine.apply(&Event::Schedule(id)).expect("schedule");
                s.engine.apply(&Event::Unschedule(id)).expect("unschedule");
            }
            let after = s.engine.work();
            eprintln!(
                "work n={n} cell={cell}: per schedule+unschedule pair {:.1} full + {:.1} delta re-scores, {:.0} cells",
                (after.full_rescores - before.full_rescores) as f64 / events as f64,
                (after.delta_rescores - before.delta_rescores) as f64 / events as f64,
                (after.cells - before.cells) as f64 / events as f64
            );
            let id0 = s.requested[0];
            group.bench_with_input(BenchmarkId::new("contribution", n), &n, |b, _| {
                let ov = s.engine.overlay(id0).expect("exists");
                b.iter(|| black_box(contribution(ov, s.engine.pending_matrix())))
            });
            group.bench_with_input(BenchmarkId::new("ranking_iterate", n), &n, |b, _| {
                b.iter(|| black_box(s.engine.requested_ranking().map(|e| e.contribution).sum::<f64>()))
            });
            group.bench_with_input(BenchmarkId::new("ranking_from_scratch", n), &n, |b, _| {
                b.iter(|| {
                    let mut v: Vec<(f64, u32)> = s
                        .requested
                        .iter()
                        .map(|&id| (contribution(s.engine.overlay(id).expect("exists"), s.engine.pending_matrix()), id))
                        .collect();
                    v.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
                    black_box(v)
                })
            });
            // The service's read-out of a ranking (top 32 requested, bottom 32 pending) right
            // after an event, as the iterators give it and in prefetched batches (what the
            // service uses); the event (a schedule and its suggestions) and the unschedule that
            // restores the state are not timed.
            for batched in [false, true] {
                let name = if batched { "top_32_after_event_batched" } else { "top_32_after_event_iterators" };
                group.bench_with_input(BenchmarkId::new(name, n), &n, |b, _| {
                    let mut k = 0usize;
                    let mut out = Vec::with_capacity(64);
                    b.iter_custom(|iters| {
                        let mut total = Duration::ZERO;
                        for _ in 0..iters {
                            let id = s.requested[k % s.requested.len()];
                            k += 7;
                            s.engine.apply(&Event::Schedule(id)).expect("schedule");
                            black_box((s.engine.suggest_add(), s.engine.suggest_shed()));
                            out.clear();
                            let t = Instant::now();
                            if batched {
                                s.engine.ranked_entries(32, |e| out.push(e));
                            } else {
                                out.extend(s.engine.requested_ranking().take(32));
                                out.extend(s.engine.pending_ranking().take(32));
                            }
                            total += t.elapsed();
                            black_box(&out);
                            s.engine.apply(&Event::Unschedule(id)).expect("unschedule");
                        }
                        total
                    })
                });
            }
            // Schedule alone is timed; the untimed unschedule restores the state.
            group.bench_with_input(BenchmarkId::new("event_schedule", n), &n, |b, _| {
                let mut k = 0usize;
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        let id = s.requested[k % s.requested.len()];
                        k += 7;
                        let t = Instant::now();
                        s.engine.apply(&Event::Schedule(id)).expect("schedule");
                        total += t.elapsed();
                        s.engine.apply(&Event::Unschedule(id)).expect("unschedule");
                    }
                    total
                })
            });
            // The same with the core's L2 evicted before each event (an 8 MiB sweep, untimed), as
            // in a service whose host does other work between events: small sites no longer run
            // from a hot L2, so the ratio shows the algorithm rather than the cache hierarchy.
            group.bench_with_input(BenchmarkId::new("event_schedule_cold", n), &n, |b, _| {
                let mut k = 0usize;
                let mut evict = vec![1u64; 1 << 20];
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        let id = s.requested[k % s.requested.len()];
                        k += 7;
                        for v in evict.iter_mut().step_by(8) {
                            *v = v.wrapping_add(1);
                        }
                        black_box(&evict);
                        let t = Instant::now();
                        s.engine.apply(&Event::Schedule(id)).expect("schedule");
                        total += t.elapsed();
                        s.engine.apply(&Event::Unschedule(id)).expect("unschedule");
                    }
                    total
                })
            });
            group.bench_with_input(BenchmarkId::new("event_unschedule", n), &n, |b, _| {
                let mut k = 0usize;
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        let id = s.pending[k % s.pending.len()];
                        k += 7;
                        let t = Instant::now();
                        s.engine.apply(&Event::Unschedule(id)).expect("unschedule");
                        total += t.elapsed();
                        s.engine.apply(&Event::Schedule(id)).expect("schedule");
                    }
                    total
                })
            });
            // A 2 m x 2 m terrain patch (a rock found) at cycling places; raised, then restored.
            let g = *s.engine.geometry();
            let side = (2.0 / cell) as usize;
            group.bench_with_input(BenchmarkId::new("event_terrain_patch", n), &n, |b, _| {
                let mut k = 0usize;
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        let row0 = (k * 37) % (g.rows - side);
                        let col0 = (k * 53) % (g.cols - side);
                        k += 1;
                        let window = CellWindow { row0, col0, rows: side, cols: side };
                        let old = s.engine.terrain().window_values(&window).expect("inside");
                        let raised = old.iter().map(|v| v + 0.4).collect();
                        let t = Instant::now();
                        s.engine.apply(&Event::TerrainPatch(GridPatch { window, values: raised })).expect("patch");
                        total += t.elapsed();
                        s.engine.apply(&Event::TerrainPatch(GridPatch { window, values: old })).expect("restore");
                    }
                    total
                })
            });
        }
        group.finish();
    }
}

/// One overlay of a panorama (navcam, 360 deg) and of a narrow camera (pancam, 16 deg, looking
/// along a grid axis and diagonally) at the centre of a 60 m site, at 0.5 and 0.1 m cells: the
/// narrow overlay's cost follows the field-of-view sector's box, not the r2 disc's.
fn overlays(c: &mut Criterion) {
    for &cell in &[0.5, 0.1] {
        let t = terrain(60.0, cell, 7);
        let p = Grid::filled(*t.geometry(), 1.0f32);
        let pos = Point2::new(30.0 + 0.3 * cell, 30.0 - 0.2 * cell);
        let mut b = OverlayBuilder::new(ProductionViewshed::new());
        let mut group = c.benchmark_group(format!("engine/overlay/cell_{cell}"));
        for (name, ins, az) in [
            ("navcam", Instrument::navcam(), 0.0),
            ("pancam_az0", Instrument::pancam(), 0.0),
            ("pancam_az45", Instrument::pancam(), 45.0),
        ] {
            let cells = b.compute(&t, &p, &ins, &pos, az).window.len();
            eprintln!("overlay cell={cell} {name}: block of {cells} cells");
            group.bench_function(name, |bch| bch.iter(|| black_box(b.compute(&t, &p, &ins, black_box(&pos), az))));
        }
        group.finish();
    }
}

/// The engine's build for 10 000 navcam observations (30 % scheduled) on a 2048^2 synthetic
/// crater site of 0.5 m cells, as `benches/latency.rs` builds its largest site: one batch of
/// events (`apply_batch`: every overlay, contribution and schedule) on 1 and on 2 threads. The
/// engine itself is made untimed before each run.
fn build(c: &mut Criterion) {
    let terrain = SyntheticSite::parse("synthetic:craters?seed=7&size=2048&cell=0.5").expect("spec").generate();
    let priority = Grid::filled(*terrain.geometry(), 1.0f32);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10_000 ^ 2048);
    let mut events = Vec::new();
    for id in 0..10_000u32 {
        let position = Point2::new(rng.random::<f64>() * 1024.0, rng.random::<f64>() * 1024.0);
        events.push(Event::Add(ObservationSpec { id, instrument: 0, position, azimuth_deg: 0.0, cost: 1.0 }));
        if rng.random::<f64>() < 0.3 {
            events.push(Event::Schedule(id));
        }
    }
    let mut group = c.benchmark_group("engine/build_10000_obs_2048");
    group.sample_size(10).measurement_time(Duration::from_secs(20));
    for threads in [1usize, 2] {
        group.bench_function(format!("threads_{threads}"), |b| {
            b.iter_batched(
                || {
                    CoverageEngine::new(
                        terrain.clone(),
                        priority.clone(),
                        vec![Instrument::navcam()],
                        EngineConfig::default(),
                    )
                    .expect("engine")
                    .with_threads(Threads::count(threads))
                },
                |mut e| {
                    e.apply_batch(&events).expect("applies");
                    e
                },
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

criterion_group! { name = engine; config = cfg(); targets = kernels, overlays, build }
criterion_main!(engine);
