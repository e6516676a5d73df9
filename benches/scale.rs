//! Scale: 100 to 100 000 navcam observations on 2048^2 and 4096^2 synthetic crater sites
//! (0.5 m cells, a 30 % share scheduled, as `benches/latency.rs` builds its sites), each built
//! in a process of its own on 1 and on 2 threads. Per site and count:
//!
//! * the build: synthetic terrain generation and the engine's build (every observation's overlay
//!   and initial contributions through `apply_batch`), wall time on 1 and 2 threads, and the
//!   speedup the threads' CPU times imply for an idle machine (from `/proc/self/task/*/stat`,
//!   10 ms ticks): the serial run's CPU time over the calling thread's CPU time plus the
//!   workers' shared evenly ("balanced"), or plus the busiest worker's (a lower bound: on a
//!   loaded machine a worker the others' load delays leaves work to the other; the engine's
//!   ordered application of the events runs on a worker too, beside the computation of the
//!   next overlays, so the calling thread only waits). On a machine
//!   shared with other work the wall ratio mixes in the others' load, the CPU-time ones do
//!   not; the ratio of total CPU time (2 threads / 1) shows what the parallel path adds;
//! * peak RSS (VmHWM) and the memory per observation ((VmRSS after the build - before the first
//!   observation) / n), of the 1-thread process;
//! * the cost of a schedule event (median; an untimed unschedule restores the state) and of a
//!   2 m x 2 m terrain patch (median; an untimed patch restores the terrain), on 1 thread;
//! * the growth exponents: log-log slopes between successive counts, and the least-squares
//!   slope over all of them.
//!
//! `cargo bench --bench scale` runs everything (a few minutes on an idle 2-core machine, about
//! 5 GB of memory at 100 000 observations); `cargo bench --bench scale -- --quick` runs 100 /
//! 1 000 / 10 000 on 2048^2 and 100 / 1 000 on 4096^2 with fewer events.
#![allow(clippy::print_stdout)]

use std::process::Command;
use std::time::Instant;

use covrank_component::engine::instrument::Instrument;
use covrank_component::engine::terrain::synthetic::SyntheticSite;
use covrank_component::engine::{
    CellWindow, CoverageEngine, EngineConfig, Event, Grid, GridPatch, ObsState, ObservationSpec, Point2, Threads,
    Workers,
};
use rand::{Rng, SeedableRng};

/// What one child process measured.
#[derive(Debug, Clone, Copy, Default)]
struct Run {
    generate_s: f64,
    build_s: f64,
    /// CPU seconds of the terrain generation and of the build: the calling thread's, all the
    /// workers' together, the busiest worker's
    generate_cpu: Cpu,
    build_cpu: Cpu,
    base_kb: f64,
    after_kb: f64,
    peak_kb: f64,
    schedule_us: f64,
    patch_us: f64,
}

/// CPU seconds of a piece of work: the calling thread's, the workers' together, the busiest
/// worker's.
#[derive(Debug, Clone, Copy, Default)]
struct Cpu {
    main: f64,
    workers: f64,
    busiest: f64,
}

impl Cpu {
    /// Its time on an idle machine with `threads` workers sharing the parallel part evenly.
    fn balanced(&self, threads: usize) -> f64 {
        self.main + self.workers / threads as f64
    }
    /// Its time if the busiest worker's share were the imbalance of the work itself (on a
    /// loaded machine part of it is the other load's).
    fn busiest(&self) -> f64 {
        self.main + self.busiest
    }
    fn total(&self) -> f64 {
        self.main + self.workers
    }
}

const FIELDS: usize = 13;

impl Run {
    fn to_line(self) -> String {
        let (g, b) = (self.generate_cpu, self.build_cpu);
        let v = [
            self.generate_s,
            self.build_s,
            g.main,
            g.workers,
            g.busiest,
            b.main,
            b.workers,
            b.busiest,
            self.base_kb,
            self.after_kb,
            self.peak_kb,
            self.schedule_us,
            self.patch_us,
        ];
        format!("SCALE {}", v.map(|x| x.to_string()).join(" "))
    }

    fn parse(out: &str) -> Option<Run> {
        let line = out.lines().find_map(|l| l.strip_prefix("SCALE "))?;
        let v: Vec<f64> = line.split(' ').filter_map(|x| x.parse().ok()).collect();
        (v.len() == FIELDS).then(|| Run {
            generate_s: v[0],
            build_s: v[1],
            generate_cpu: Cpu { main: v[2], workers: v[3], busiest: v[4] },
            build_cpu: Cpu { main: v[5], workers: v[6], busiest: v[7] },
            base_kb: v[8],
            after_kb: v[9],
            peak_kb: v[10],
            schedule_us: v[11],
            patch_us: v[12],
        })
    }
}

/// A `kB` line of /proc/self/status (VmRSS, VmHWM).
fn status_kb(key: &str) -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(f64::NAN)
}

/// CPU seconds (user + system) of every thread of this process, by thread id, and whether it
/// is the calling (main) thread.
fn thread_cpu() -> Vec<(u64, bool, f64)> {
    let pid = std::process::id() as u64;
    let tick = 100.0; // USER_HZ on Linux
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else { return Vec::new() };
    let mut v = Vec::new();
    for e in dir.flatten() {
        let Some(tid) = e.file_name().to_str().and_then(|t| t.parse::<u64>().ok()) else { continue };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else { continue };
        // fields after the command name (which ends with the last ')'): state is field 3,
        // utime 14 and stime 15
        let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else { continue };
        let f: Vec<&str> = rest.split_whitespace().collect();
        let (Some(u), Some(s)) =
            (f.get(11).and_then(|x| x.parse::<f64>().ok()), f.get(12).and_then(|x| x.parse::<f64>().ok()))
        else {
            continue;
        };
        v.push((tid, tid == pid, (u + s) / tick));
    }
    v
}

/// The CPU time of the work between two [`thread_cpu`] readings.
fn cpu_between(before: &[(u64, bool, f64)], after: &[(u64, bool, f64)]) -> Cpu {
    let delta = |tid: u64, t: f64| t - before.iter().find(|b| b.0 == tid).map_or(0.0, |b| b.2);
    let main: f64 = after.iter().filter(|a| a.1).map(|a| delta(a.0, a.2)).sum();
    let others: Vec<f64> = after.iter().filter(|a| !a.1).map(|a| delta(a.0, a.2)).collect();
    Cpu { main, workers: others.iter().sum(), busiest: others.iter().copied().fold(0.0, f64::max) }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

/// One site and count on `threads` threads, in this process.
fn child(size: usize, n: usize, threads: usize, events: usize) -> Run {
    let workers = Workers::new(Threads::count(threads));
    let cpu0 = thread_cpu();
    let t = Instant::now();
    let terrain = SyntheticSite::parse(&format!("synthetic:craters?seed=7&size={size}&cell=0.5"))
        .expect("spec")
        .generate_on(&workers);
    let generate_s = t.elapsed().as_secs_f64();
    let cpu1 = thread_cpu();
    let g = *terrain.geometry();
    let priority = Grid::filled(g, 1.0f32);
    let mut engine = CoverageEngine::new(terrain, priority, vec![Instrument::navcam()], EngineConfig::default())
        .expect("engine")
        .with_workers(workers);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(n as u64 ^ size as u64);
    let side = size as f64 * 0.5;
    let mut batch = Vec::with_capacity(n + n / 3);
    let mut requested = Vec::new();
    for id in 0..n as u32 {
        let position = Point2::new(rng.random::<f64>() * side, rng.random::<f64>() * side);
        batch.push(Event::Add(ObservationSpec { id, instrument: 0, position, azimuth_deg: 0.0, cost: 1.0 }));
        if rng.random::<f64>() < 0.3 {
            batch.push(Event::Schedule(id));
        } else {
            requested.push(id);
        }
    }
    let base_kb = status_kb("VmRSS:");
    let cpu2 = thread_cpu();
    let t = Instant::now();
    engine.apply_batch(&batch).expect("the batch applies");
    let build_s = t.elapsed().as_secs_f64();
    let cpu3 = thread_cpu();
    drop(batch);
    let after_kb = status_kb("VmRSS:");
    let peak_kb = status_kb("VmHWM:");
    assert_eq!(engine.counts().requested, requested.len());
    // events on the serial path: their cost, not the pool's wake-ups
    let mut engine = engine.with_threads(Threads::SERIAL);
    let mut schedule = Vec::with_capacity(events);
    for k in 0..events {
        let id = requested[(k * 7) % requested.len()];
        let t = Instant::now();
        engine.apply(&Event::Schedule(id)).expect("schedule");
        schedule.push(t.elapsed().as_secs_f64() * 1e6);
        engine.apply(&Event::Unschedule(id)).expect("unschedule");
    }
    let mut patch = Vec::with_capacity(events);
    for k in 0..events {
        let (row0, col0) = ((k * 37) % (g.rows - 4), (k * 53) % (g.cols - 4));
        let window = CellWindow { row0, col0, rows: 4, cols: 4 };
        let old = engine.terrain().window_values(&window).expect("inside");
        let raised = old.iter().map(|v| v + 0.4).collect();
        let t = Instant::now();
        engine.apply(&Event::TerrainPatch(GridPatch { window, values: raised })).expect("patch");
        patch.push(t.elapsed().as_secs_f64() * 1e6);
        engine.apply(&Event::TerrainPatch(GridPatch { window, values: old })).expect("restore");
    }
    assert!(engine.state(requested[0]) == Some(ObsState::Requested));
    Run {
        generate_s,
        build_s,
        generate_cpu: cpu_between(&cpu0, &cpu1),
        build_cpu: cpu_between(&cpu2, &cpu3),
        base_kb,
        after_kb,
        peak_kb,
        schedule_us: median(schedule),
        patch_us: median(patch),
    }
}

/// Runs [`child`] in a process of its own (peak RSS is per process).
fn spawn(size: usize, n: usize, threads: usize, events: usize) -> Option<Run> {
    let exe = std::env::current_exe().ok()?;
    let out = Command::new(exe)
        .args(["--child", &size.to_string(), &n.to_string(), &threads.to_string(), &events.to_string()])
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!("{size}^2, {n} observations, {threads} threads: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    Run::parse(&String::from_utf8_lossy(&out.stdout))
}

/// The least-squares slope of ln y over ln x.
fn fit(points: &[(f64, f64)]) -> f64 {
    let p: Vec<(f64, f64)> =
        points.iter().filter(|(x, y)| *x > 0.0 && *y > 0.0).map(|(x, y)| (x.ln(), y.ln())).collect();
    if p.len() < 2 {
        return f64::NAN;
    }
    let k = p.len() as f64;
    let (mx, my) = (p.iter().map(|q| q.0).sum::<f64>() / k, p.iter().map(|q| q.1).sum::<f64>() / k);
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    sxy / sxx
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--child") {
        let num = |k: usize| args.get(i + k).and_then(|v| v.parse::<usize>().ok()).expect("child arguments");
        println!("{}", child(num(1), num(2), num(3), num(4)).to_line());
        return;
    }
    let quick = args.iter().any(|a| a == "--quick");
    let plan: Vec<(usize, Vec<usize>)> = if quick {
        vec![(2048, vec![100, 1_000, 10_000]), (4096, vec![100, 1_000])]
    } else {
        vec![(2048, vec![100, 1_000, 10_000, 100_000]), (4096, vec![100, 1_000, 10_000, 100_000])]
    };
    let events = if quick { 200 } else { 2_000 };
    println!(
        "| site | observations | terrain 1 thr s | terrain 2 thr s | build 1 thr s | build 2 thr s | build wall \
         ratio | build CPU ratio, balanced | build CPU ratio, busiest worker | terrain CPU ratio, balanced | CPU \
         2 thr / 1 thr | peak RSS MB | bytes / observation | schedule µs p50 | terrain patch µs p50 |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut results: Vec<(usize, usize, Run, Run)> = Vec::new();
    for (size, counts) in &plan {
        for &n in counts {
            let (Some(one), Some(two)) = (spawn(*size, n, 1, events), spawn(*size, n, 2, events)) else { continue };
            let per_obs = (one.after_kb - one.base_kb) * 1024.0 / n as f64;
            let (b1, b2, g1, g2) = (one.build_cpu, two.build_cpu, one.generate_cpu, two.generate_cpu);
            println!(
                "| {size}^2 | {n} | {:.3} | {:.3} | {:.3} | {:.3} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0} | {:.0} \
                 | {:.1} | {:.1} |",
                one.generate_s,
                two.generate_s,
                one.build_s,
                two.build_s,
                one.build_s / two.build_s,
                b1.total() / b2.balanced(2),
                b1.total() / b2.busiest(),
                g1.total() / g2.balanced(2),
                (b2.total() + g2.total()) / (b1.total() + g1.total()),
                one.peak_kb / 1024.0,
                per_obs,
                one.schedule_us,
                one.patch_us,
            );
            results.push((*size, n, one, two));
        }
    }
    println!();
    println!("Growth exponents (d ln y / d ln n between successive counts; least squares over all):");
    println!();
    println!("| metric | site | slopes | fit |");
    println!("|---|---|---|---|");
    type Metric = fn(&Run, &Run, usize) -> f64;
    let metrics: [(&str, Metric); 6] = [
        ("build, 1 thread", |a, _, _| a.build_s),
        ("build, 2 threads", |_, b, _| b.build_s),
        ("peak RSS", |a, _, _| a.peak_kb),
        ("memory of the observations", |a, _, _| (a.after_kb - a.base_kb).max(0.0)),
        ("schedule event", |a, _, _| a.schedule_us),
        ("terrain patch event", |a, _, _| a.patch_us),
    ];
    for (name, m) in metrics {
        for (size, _) in &plan {
            let pts: Vec<(f64, f64)> =
                results.iter().filter(|r| r.0 == *size).map(|r| (r.1 as f64, m(&r.2, &r.3, r.1))).collect();
            let slopes: Vec<String> =
                pts.windows(2).map(|w| format!("{:.2}", (w[1].1 / w[0].1).ln() / (w[1].0 / w[0].0).ln())).collect();
            println!("| {name} | {size}^2 | {} | {:.2} |", slopes.join(", "), fit(&pts));
        }
    }
}
