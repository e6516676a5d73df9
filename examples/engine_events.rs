//! Schedule events on the site of `benches/engine.rs` (`engine/cell_*/event_schedule/N`: the same
//! terrain, density, states and event order), for profilers that need a plain binary:
//! `target/release/examples/engine_events <n> <cell_m> <pairs>` runs `pairs` schedule +
//! unschedule pairs and prints the median schedule time and the engine's work counters. Under
//! `valgrind --tool=callgrind --cache-sim=yes --toggle-collect='*engine_events::timed_schedule*'`
//! only the schedule events are counted (the set-up and the untimed unschedule are not), so
//! the per-function cache misses of one event at n = 100 and n = 10 000 compare directly.
//!
//! `engine_events <n> <cell_m> <count> execute` instead commits and executes `count` of the
//! pending observations (every third, in id order; an execute cannot be undone, so each is a
//! different observation on the same site) and prints the median execute time.

use std::hint::black_box;
use std::time::Instant;

use covrank_component::engine::{CoverageEngine, Event};

#[path = "../benches/common/engine_site.rs"]
mod engine_site;

/// One schedule event (a separate function so that callgrind can collect inside it only).
#[inline(never)]
fn timed_schedule(engine: &mut CoverageEngine, id: u32) {
    engine.apply(&Event::Schedule(black_box(id))).expect("schedule");
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 4 && !(args.len() == 5 && args[4] == "execute") {
        eprintln!("usage: engine_events <n> <cell_m> <pairs> | engine_events <n> <cell_m> <count> execute");
        std::process::exit(2);
    }
    let n: usize = args[1].parse().expect("n");
    let cell: f64 = args[2].parse().expect("cell");
    let pairs: usize = args[3].parse().expect("pairs");
    let engine_site::Site { mut engine, requested, pending, setup } = engine_site::site(n, cell);
    eprintln!(
        "n={n} cell={cell}: {} requested, {} pending, set up in {:.3} s",
        requested.len(),
        pending.len(),
        setup.as_secs_f64()
    );
    if args.len() == 5 {
        executes(&mut engine, &pending, n, cell, pairs);
        return;
    }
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

/// Commits and executes `count` pending observations (every third); prints the median execute.
fn executes(engine: &mut CoverageEngine, pending: &[u32], n: usize, cell: f64, count: usize) {
    let before = engine.work();
    let mut times = Vec::with_capacity(count);
    for &id in pending.iter().step_by(3).take(count) {
        engine.apply(&Event::Commit(id)).expect("commit");
        let t = Instant::now();
        engine.apply(&Event::Execute(black_box(id))).expect("execute");
        times.push(t.elapsed().as_secs_f64());
    }
    let after = engine.work();
    times.sort_by(f64::total_cmp);
    let median = times.get(times.len() / 2).copied().unwrap_or(0.0);
    let m = times.len().max(1) as f64;
    eprintln!(
        "n={n} cell={cell} executes={}: execute median {:.2} us; per execute {:.1} full + {:.1} delta re-scores, {:.0} cells",
        times.len(),
        median * 1e6,
        (after.full_rescores - before.full_rescores) as f64 / m,
        (after.delta_rescores - before.delta_rescores) as f64 / m,
        (after.cells - before.cells) as f64 / m
    );
}
