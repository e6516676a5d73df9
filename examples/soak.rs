//! Soak: drives `--events` (default 1 000 000) observation events with a bounded live set
//! (`--live`, default 200 slots: add, schedule, unschedule, commit, rescind, withdraw, never
//! execute) through a live `covrank serve` child, samples the service's resident memory from
//! `/proc/<pid>/status` as it goes, checks every answer was an `OK` (nothing lost or refused),
//! and at the end checks the service's full ranking and scores equal an in-process engine fed
//! the same events (ids, states and contributions bit for bit).
//!
//! `cargo build --release --bin covrank --example soak && target/release/examples/soak`
//! (`--covrank PATH` if the binary is elsewhere; `--scenario`, `--seed`; `--plot FILE` draws the
//! service's resident memory against the events sent, as `RELIABILITY.md` shows it).
#![allow(clippy::print_stdout, reason = "a report: the memory samples are its output")]

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use covrank_component::client::{Client, ClientConfig, ClientError};
use covrank_component::engine::{EngineConfig, Event, ObsState, ObservationSpec, Point2, Scenario};
use covrank_host_example::ipc::send_event;
use covrank_ipc_types as wire;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const T: Duration = Duration::from_secs(30);
/// Events sent before their answers are read (fewer than the answers buffer holds).
const BATCH: usize = 64;

struct Args {
    events: u64,
    live: u32,
    seed: u64,
    covrank: PathBuf,
    scenario: PathBuf,
    plot: Option<PathBuf>,
}

fn args() -> Args {
    let exe = std::env::current_exe().ok();
    let default_bin = exe.as_ref().and_then(|e| e.parent()?.parent()).map(|d| d.join("covrank"));
    let mut a = Args {
        events: 1_000_000,
        live: 200,
        seed: 1,
        covrank: default_bin.unwrap_or_else(|| PathBuf::from("covrank")),
        scenario: PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/scenarios/small.toml")),
        plot: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().unwrap_or_else(|| panic!("{flag} needs a value"));
        match flag.as_str() {
            "--events" => a.events = value.parse().expect("--events N"),
            "--live" => a.live = value.parse().expect("--live N"),
            "--seed" => a.seed = value.parse().expect("--seed N"),
            "--covrank" => a.covrank = value.into(),
            "--scenario" => a.scenario = value.into(),
            "--plot" => a.plot = Some(value.into()),
            other => panic!("unknown argument {other}"),
        }
    }
    a
}

/// Resident memory of a process, kB.
fn rss_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The next legal event of a random slot (ids `1000 + slot`).
fn next_event(rng: &mut ChaCha8Rng, slots: &mut [Option<ObsState>], instruments: u16) -> Event {
    let slot = rng.random_range(0..slots.len());
    let id = 1000 + slot as u32;
    let roll = rng.random_range(0..10u32);
    let (event, state) = match slots[slot] {
        None => {
            let spec = ObservationSpec {
                id,
                instrument: rng.random_range(0..instruments),
                position: Point2::new(rng.random_range(2.0..46.0), rng.random_range(2.0..46.0)),
                azimuth_deg: rng.random_range(0.0..360.0),
                cost: rng.random_range(1.0..3.0),
            };
            (Event::Add(spec), Some(ObsState::Requested))
        }
        Some(ObsState::Requested) if roll < 7 => (Event::Schedule(id), Some(ObsState::Pending)),
        Some(ObsState::Pending) if roll < 4 => (Event::Unschedule(id), Some(ObsState::Requested)),
        Some(ObsState::Pending) if roll < 7 => (Event::Commit(id), Some(ObsState::Committed)),
        Some(ObsState::Committed) if roll < 6 => (Event::Rescind(id), Some(ObsState::Requested)),
        Some(_) => (Event::Withdraw(id), None),
    };
    slots[slot] = state;
    event
}

/// Waits for the answer of every message sent and not yet checked: each must be an `OK` without
/// a sequence gap (an answer lost or refused fails the soak).
fn check_answers(
    c: &mut Client,
    unchecked: &mut std::collections::VecDeque<u64>,
) -> Result<(), Box<dyn std::error::Error>> {
    while let Some(seq) = unchecked.pop_front() {
        let ans = c.wait_answer(seq, T)?;
        if ans.code != wire::OK || ans.flags != 0 {
            return Err(format!("message {seq}: code {} flags {}", ans.code, ans.flags).into());
        }
    }
    Ok(())
}

fn state_code(s: ObsState) -> u8 {
    covrank_component::service::edge::wire_state(s)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a = args();
    let prefix = format!("soak-{}", std::process::id());
    let mut engine = Scenario::load(&a.scenario)?.build(&EngineConfig::default())?;
    let instruments = u16::try_from(engine.instruments().len())?;
    let mut child = Command::new(&a.covrank)
        .args(["serve", "--scenario"])
        .arg(&a.scenario)
        .args(["--prefix", &prefix, "--mode", "sleep"])
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()?;
    let pid = child.id();
    let mut cfg = ClientConfig::new(&prefix);
    cfg.connect_timeout = Duration::from_secs(60);
    let mut c = Client::connect(cfg)?;
    let probe = Instant::now();
    for _ in 0..100 {
        c.check_service()?;
    }
    let probe_us = probe.elapsed().as_secs_f64() * 1e4;

    let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
    let mut slots = vec![None; a.live as usize];
    let start_rss = rss_kb(pid).unwrap_or(0);
    let mut samples = vec![(0u64, start_rss)];
    let every = (a.events / 100).max(1);
    let started = Instant::now();
    let mut sent = 0u64;
    let mut unchecked = std::collections::VecDeque::with_capacity(BATCH);
    while sent < a.events {
        let e = next_event(&mut rng, &mut slots, instruments);
        engine.apply(&e).map_err(|err| format!("event {sent} refused in process: {err}"))?;
        let seq = loop {
            match send_event(&mut c, &e) {
                Ok(s) => break s,
                // the service's buffer is full: read what it answered, then send again
                Err(ClientError::NotDelivered { sequence }) => {
                    c.set_next_sequence(sequence);
                    check_answers(&mut c, &mut unchecked)?;
                    std::thread::yield_now();
                }
                Err(e) => return Err(e.into()),
            }
        };
        unchecked.push_back(seq);
        sent += 1;
        if unchecked.len() == BATCH {
            check_answers(&mut c, &mut unchecked)?;
        }
        if sent.is_multiple_of(every) {
            samples.push((sent, rss_kb(pid).unwrap_or(0)));
        }
    }
    check_answers(&mut c, &mut unchecked)?;
    let secs = started.elapsed().as_secs_f64();
    let full = c.full_ranking(T)?;
    let end_rss = rss_kb(pid).unwrap_or(0);
    samples.push((sent, end_rss));

    let requested: Vec<(u32, u8, u64)> =
        engine.requested_ranking().map(|e| (e.id, state_code(e.state), e.contribution.to_bits())).collect();
    let pending: Vec<(u32, u8, u64)> =
        engine.pending_ranking().map(|e| (e.id, state_code(e.state), e.contribution.to_bits())).collect();
    let wire_view = |v: &[wire::RankEntry]| -> Vec<(u32, u8, u64)> {
        v.iter().map(|e| (e.id, e.state, e.contribution.to_bits())).collect()
    };
    let equal = wire_view(&full.requested) == requested
        && wire_view(&full.pending) == pending
        && full.header.executed_score.to_bits() == engine.executed_score().to_bits()
        && full.header.pending_score.to_bits() == engine.pending_score().to_bits();

    drop(c);
    let _ = Command::new("kill").args(["-TERM", &pid.to_string()]).status();
    let _ = child.wait();

    let peak = samples.iter().map(|s| s.1).max().unwrap_or(0);
    println!("events,service_rss_kb");
    for (n, kb) in &samples {
        println!("{n},{kb}");
    }
    println!(
        "soak: {sent} events in {secs:.1} s ({:.0} events/s), live set <= {} slots; service RSS start {start_rss} kB, peak {peak} kB, end {end_rss} kB; {} requested + {} pending at the end; liveness probe {probe_us:.1} us",
        sent as f64 / secs,
        a.live,
        requested.len(),
        pending.len()
    );
    println!("soak: service scores and full ranking equal the in-process engine: {equal}");
    if let Some(path) = &a.plot {
        plot(path, &samples, a.live)?;
        println!("plot: {}", path.display());
    }
    if !equal {
        return Err("the service's final ranking differs from the in-process engine".into());
    }
    Ok(())
}

/// The service's resident memory (MB) against the events sent (thousands), from 0 up: a line
/// with a point per sample.
fn plot(path: &std::path::Path, samples: &[(u64, u64)], live: u32) -> Result<(), Box<dyn std::error::Error>> {
    use covrank_host_example::figure::{self, Entry, Key, Label, Ticked};
    use covrank_host_example::raster::colors;
    use plotters::prelude::*;

    let pts: Vec<(f64, f64)> = samples.iter().map(|&(n, kb)| (n as f64 / 1e3, kb as f64 / 1024.0)).collect();
    let x1 = pts.iter().map(|p| p.0).fold(1.0, f64::max);
    let y1 = pts.iter().map(|p| p.1).fold(1.0, f64::max) * 1.25;
    let (xa, ya) = (Ticked::new(0.0, x1, 8), Ticked::new(0.0, y1, 6));
    let entries =
        [Entry::new(Key::Line(colors::BLUE), format!("covrank serve, VmRSS (live set <= {live} observations)"))];
    let (w, h) = (760u32, 460u32);
    figure::save(path, w, h, |root| {
        figure::write(root, "Service memory during the soak", Label::new(17.0), (72, 6))?;
        let legend_y = h as i32 - figure::LEGEND_ROW as i32 - 6;
        let area = root.clone().shrink((0, 30), (w, h - 30 - figure::LEGEND_ROW - 12));
        let mut chart = ChartBuilder::on(&area)
            .margin_top(8)
            .margin_right(24)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d(xa.clone(), ya.clone())?;
        figure::axes(&area, &mut chart, Some(colors::LIGHT))?;
        figure::label_axes(&area, &chart, Some((&xa, "events sent (thousands)")), Some((&ya, "resident memory (MB)")))?;
        let color = figure::rgb(colors::BLUE);
        chart.draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?;
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
        figure::legend(root, (72, legend_y), w - 90, None, &entries)?;
        Ok(())
    })?;
    Ok(())
}
