//! The baseline a user might write instead of covrank's iceoryx2 path: the same protocol over a
//! Unix domain socket with a serde encoding (postcard, length-prefixed frames), measured in the
//! same run against covrank's zero-copy path. Both sides are threads of this process pinned to
//! cores 0 (service) and 1 (host), as in `benches/latency.rs`.
//!
//! * **Event -> ranking round trip** on a 512^2 synthetic crater site with 1 000 navcam
//!   observations (a 30 % share pending): the host schedules and unschedules requested
//!   observations in turn and waits for the answer, the ranking (scores, suggestions, top 32
//!   requested and bottom 32 pending, upper bound) and the changed window of E and P.
//!   covrank: a `CoverageService` and a `Client`, spinning (no notifications) or sleeping
//!   (WaitSet, notified). Socket: a server thread owning an engine, decoding the event,
//!   applying it and encoding the same ranking and the changed window of E and P (the event's
//!   block); blocking reads, or non-blocking reads polled in a busy loop.
//! * **Grid hand-over** from 64^2 to 4096^2 cells: the host hands a full grid of f32 values with
//!   its header to the service side, which reads its first and last value and acknowledges.
//!   covrank: the instance's `grids` stream (the host's terrain upload), the grid written once
//!   into the loaned shared memory, the acknowledgement on `answers`, both busy-polled. Socket:
//!   postcard-encoded header and values written to the socket, read and decoded into a `Vec`,
//!   a small acknowledgement back; blocking reads.
//!
//! `cargo bench --bench socket` prints a markdown table and draws the hand-over time against
//! grid cells for both paths (log-log) to `socket_grid_handover.png` in `$COVRANK_BENCH_OUT`
//! (default: the bench target's temporary directory). `COVRANK_SOCKET_ITERS` scales the sample
//! counts.
#![allow(clippy::print_stdout)]

use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Barrier};
use std::time::Instant;

use covrank_component::client::WaitMode;
use covrank_component::engine::instrument::Instrument;
use covrank_component::engine::terrain::synthetic::SyntheticSite;
use covrank_component::engine::{CoverageEngine, EngineConfig, Event, Grid, ObservationSpec, Point2};
use covrank_component::service::{CoverageService, Mode, ServiceConfig};
use covrank_component::transport::{self, Services, Side, remove_shm_files};
use covrank_host_example::figure::{self, Entry, Key, Label, Ticked};
use covrank_host_example::raster::colors;
use covrank_ipc_types::{self as wire, ServiceNames};
use hdrhistogram::Histogram;
use plotters::prelude::*;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

#[path = "common/round_trip.rs"]
mod round_trip;
use round_trip::{client_round_trips, histogram, nth_event, pin, to_histogram, us};

// ----- the engine both paths serve -----

/// The round-trip site: 512^2 cells of 0.5 m, 1 000 navcam observations, 30 % pending.
fn engine() -> (CoverageEngine, Vec<u32>) {
    let terrain = SyntheticSite::parse("synthetic:craters?seed=7&size=512&cell=0.5").expect("spec").generate();
    let priority = Grid::filled(*terrain.geometry(), 1.0f32);
    let mut e =
        CoverageEngine::new(terrain, priority, vec![Instrument::navcam()], EngineConfig::default()).expect("engine");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1000 ^ 512);
    let mut events = Vec::new();
    let mut requested = Vec::new();
    for id in 1..=1000u32 {
        let position = Point2::new(rng.random::<f64>() * 256.0, rng.random::<f64>() * 256.0);
        events.push(Event::Add(ObservationSpec { id, instrument: 0, position, azimuth_deg: 0.0, cost: 1.0 }));
        if rng.random::<f64>() < 0.3 {
            events.push(Event::Schedule(id));
        } else {
            requested.push(id);
        }
    }
    e.apply_batch(&events).expect("the site builds");
    (e, requested)
}

// ----- covrank's path -----

/// Event -> ranking + coverage round trips through a `CoverageService` thread.
fn covrank_round_trips(instance: &str, spin: bool, iters: usize, warmup: usize) -> Histogram<u64> {
    let (engine, ids) = engine();
    let stop = Arc::new(AtomicBool::new(false));
    let mut cfg = ServiceConfig::new(instance);
    cfg.mode = if spin { Mode::Spin } else { Mode::Sleep };
    cfg.notify_host = !spin;
    cfg.handle_signals = false;
    cfg.top_k = 32;
    let s = stop.clone();
    let service = std::thread::spawn(move || {
        pin(0);
        let svc = CoverageService::new(engine, cfg).expect("service");
        svc.run(|| s.load(Ordering::Relaxed)).expect("service loop");
    });
    let wait = if spin { WaitMode::Spin } else { WaitMode::Sleep };
    let trips = client_round_trips(instance, wait, !spin, &ids, iters, warmup);
    let h = to_histogram(&trips.iter().map(|t| t.total).collect::<Vec<_>>());
    stop.store(true, Ordering::Relaxed);
    let _ = service.join();
    h
}

/// Grid hand-over round trips on the instance's `grids` stream (acknowledged on `answers`),
/// busy-polled on both sides; one histogram per grid side.
fn covrank_handover(instance: &str, sides: &[usize], iters: &dyn Fn(usize) -> usize) -> Vec<Histogram<u64>> {
    let names = ServiceNames::new(instance).expect("instance name");
    let barrier = Arc::new(Barrier::new(2));
    let (b2, n2) = (barrier.clone(), names.clone());
    let sides2 = sides.to_vec();
    let counts: Vec<usize> = sides.iter().map(|&s| iters(s) + 2).collect();
    let partner = std::thread::spawn(move || {
        pin(0);
        let node = transport::node(&n2, "handover-service", false).expect("node");
        let services = Services::new(&node, &n2, Side::Service { max_monitors: 0 }).expect("services");
        let sub = services.grids.subscriber_builder().create().expect("grid subscriber");
        let answers = transport::publisher(&services.answers, "answers").expect("answers");
        b2.wait();
        for (side, total) in sides2.iter().zip(counts) {
            let mut n = 0;
            while n < total {
                match sub.receive() {
                    Ok(Some(s)) => {
                        let (seq, v) = (s.user_header().sequence, s.payload());
                        assert!(v.len() == side * side && v[0] == 0.0 && v[v.len() - 1] == (v.len() - 1) as f32);
                        drop(s);
                        while answers.send_copy(wire::Answer { sequence: seq, ..Default::default() }).unwrap_or(0) == 0
                        {
                            core::hint::spin_loop();
                        }
                        n += 1;
                    }
                    _ => core::hint::spin_loop(),
                }
            }
        }
    });
    pin(1);
    barrier.wait();
    let node = transport::node(&names, "handover-host", false).expect("node");
    let services = Services::new(&node, &names, Side::Host).expect("services");
    let answers = services.answers.subscriber_builder().create().expect("answer subscriber");
    let mut out = Vec::new();
    let mut seq = 0u64;
    for &side in sides {
        let cells = side * side;
        let grid: Vec<f32> = (0..cells).map(|i| i as f32).collect();
        let publisher = transport::slice_publisher(&services.grids, cells, false, 1, "grids").expect("grid publisher");
        let mut h = histogram();
        for i in 0..iters(side) + 2 {
            seq += 1;
            let t0 = Instant::now();
            let mut sample = publisher.loan_slice_uninit(cells).expect("loan");
            *sample.user_header_mut() = wire::GridHeader {
                sequence: seq,
                rows: side as u32,
                cols: side as u32,
                kind: wire::GRID_TERRAIN,
                scope: wire::GRID_FULL,
                ..Default::default()
            };
            let sample = sample.write_from_slice(&grid);
            sample.send().expect("send");
            loop {
                if let Ok(Some(a)) = answers.receive()
                    && a.payload().sequence == seq
                {
                    break;
                }
                core::hint::spin_loop();
            }
            if i >= 2 {
                let _ = h.record(t0.elapsed().as_nanos() as u64);
            }
        }
        out.push(h);
    }
    let _ = partner.join();
    out
}

// ----- the socket baseline -----

#[derive(Debug, Serialize, Deserialize)]
struct SocketEvent {
    sequence: u64,
    schedule: bool,
    id: u32,
}

#[derive(Debug, Serialize, Deserialize)]
struct SocketEntry {
    id: u32,
    contribution: f64,
    state: u8,
}

/// What the service answers an event with: the answer, the ranking and the changed window of
/// E and P (the event's block).
#[derive(Debug, Serialize, Deserialize)]
struct SocketRanking {
    sequence: u64,
    code: u16,
    executed_score: f64,
    pending_score: f64,
    upper_bound: f64,
    suggested_add: Option<u32>,
    suggested_shed: Option<u32>,
    requested: Vec<SocketEntry>,
    pending: Vec<SocketEntry>,
    /// row0, col0, rows, cols
    window: [u32; 4],
    executed: Vec<f32>,
    pending_values: Vec<f32>,
}

#[derive(Debug, Serialize)]
struct SocketGridOut<'a> {
    sequence: u64,
    rows: u32,
    cols: u32,
    values: &'a [f32],
}

#[derive(Debug, Deserialize)]
struct SocketGridIn {
    sequence: u64,
    rows: u32,
    cols: u32,
    values: Vec<f32>,
}

/// Writes one frame: the length (u32, little-endian) and the postcard encoding of `v`.
fn send<T: Serialize>(s: &mut UnixStream, v: &T, buf: &mut Vec<u8>) {
    buf.clear();
    buf.extend_from_slice(&[0; 4]);
    let body = postcard::to_extend(v, std::mem::take(buf)).expect("encode");
    *buf = body;
    let len = (buf.len() - 4) as u32;
    buf[..4].copy_from_slice(&len.to_le_bytes());
    s.write_all(buf).expect("socket write");
}

/// Fills `out` from the socket, busy-polling a non-blocking socket when `spin`.
fn read_all(s: &mut UnixStream, out: &mut [u8], spin: bool) -> bool {
    let mut got = 0;
    while got < out.len() {
        match s.read(&mut out[got..]) {
            Ok(0) => return false,
            Ok(n) => got += n,
            Err(e) if spin && e.kind() == ErrorKind::WouldBlock => core::hint::spin_loop(),
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => return false,
        }
    }
    true
}

/// Reads one frame into `buf` (its body); false at the end of the stream.
fn recv(s: &mut UnixStream, buf: &mut Vec<u8>, spin: bool) -> bool {
    let mut len = [0u8; 4];
    if !read_all(s, &mut len, spin) {
        return false;
    }
    buf.resize(u32::from_le_bytes(len) as usize, 0);
    read_all(s, buf, spin)
}

fn entries(it: impl Iterator<Item = covrank_component::engine::RankEntry>) -> Vec<SocketEntry> {
    it.take(32).map(|e| SocketEntry { id: e.id, contribution: e.contribution, state: e.state as u8 }).collect()
}

/// The socket service: decode, apply, answer with the ranking and the changed window.
fn socket_service(mut s: UnixStream, mut engine: CoverageEngine, spin: bool) {
    pin(0);
    s.set_nonblocking(spin).expect("socket mode");
    let (mut inb, mut outb) = (Vec::new(), Vec::new());
    while recv(&mut s, &mut inb, spin) {
        let ev: SocketEvent = postcard::from_bytes(&inb).expect("decode");
        let event = if ev.schedule { Event::Schedule(ev.id) } else { Event::Unschedule(ev.id) };
        let code = u16::from(engine.apply(&event).is_err());
        let w = engine.overlay(ev.id).map(|o| o.window).unwrap_or_default();
        let window_of = |m: &Grid<f32>| -> Vec<f32> { m.window_rows(&w).flat_map(|r| r.iter().copied()).collect() };
        let r = SocketRanking {
            sequence: ev.sequence,
            code,
            executed_score: engine.executed_score(),
            pending_score: engine.pending_score(),
            upper_bound: engine.upper_bound(32),
            suggested_add: engine.suggest_add(),
            suggested_shed: engine.suggest_shed(),
            requested: entries(engine.requested_ranking()),
            pending: entries(engine.pending_ranking()),
            window: [w.row0 as u32, w.col0 as u32, w.rows as u32, w.cols as u32],
            executed: window_of(engine.executed_matrix()),
            pending_values: window_of(engine.pending_matrix()),
        };
        send(&mut s, &r, &mut outb);
    }
}

/// Event -> ranking + changed window round trips over the socket; the host applies the window
/// to its copies of E and P.
fn socket_round_trips(spin: bool, iters: usize, warmup: usize) -> Histogram<u64> {
    let (engine, ids) = engine();
    let g = *engine.geometry();
    let (mut host, server) = UnixStream::pair().expect("socket pair");
    let service = std::thread::spawn(move || socket_service(server, engine, spin));
    pin(1);
    host.set_nonblocking(spin).expect("socket mode");
    let (mut e_copy, mut p_copy) = (vec![0.0f32; g.len()], vec![0.0f32; g.len()]);
    let (mut inb, mut outb) = (Vec::new(), Vec::new());
    let mut h = histogram();
    for i in 0..iters + warmup {
        let (schedule, id) = match nth_event(&ids, i) {
            Event::Schedule(id) => (true, id),
            Event::Unschedule(id) => (false, id),
            _ => unreachable!("the runs schedule and unschedule only"),
        };
        let t0 = Instant::now();
        send(&mut host, &SocketEvent { sequence: i as u64, schedule, id }, &mut outb);
        assert!(recv(&mut host, &mut inb, spin), "the service hung up");
        let r: SocketRanking = postcard::from_bytes(&inb).expect("decode");
        let [row0, col0, rows, cols] = r.window.map(|v| v as usize);
        for k in 0..rows {
            let (a, b) = ((row0 + k) * g.cols + col0, k * cols);
            e_copy[a..a + cols].copy_from_slice(&r.executed[b..b + cols]);
            p_copy[a..a + cols].copy_from_slice(&r.pending_values[b..b + cols]);
        }
        let dt = t0.elapsed();
        assert!(r.sequence == i as u64 && r.code == 0, "answer {} code {}", r.sequence, r.code);
        if i >= warmup {
            let _ = h.record(dt.as_nanos() as u64);
        }
    }
    drop(host);
    let _ = service.join();
    h
}

/// Grid hand-over round trips over the socket (blocking reads); one histogram per side.
fn socket_handover(sides: &[usize], iters: &dyn Fn(usize) -> usize) -> Vec<Histogram<u64>> {
    let (mut host, mut server) = UnixStream::pair().expect("socket pair");
    let partner = std::thread::spawn(move || {
        pin(0);
        let (mut inb, mut outb) = (Vec::new(), Vec::new());
        while recv(&mut server, &mut inb, false) {
            let g: SocketGridIn = postcard::from_bytes(&inb).expect("decode");
            let v = &g.values;
            assert!(v.len() == (g.rows * g.cols) as usize && v[0] == 0.0 && v[v.len() - 1] == (v.len() - 1) as f32);
            send(&mut server, &g.sequence, &mut outb);
        }
    });
    pin(1);
    let (mut inb, mut outb) = (Vec::new(), Vec::new());
    let mut out = Vec::new();
    let mut seq = 0u64;
    for &side in sides {
        let grid: Vec<f32> = (0..side * side).map(|i| i as f32).collect();
        let mut h = histogram();
        for i in 0..iters(side) + 2 {
            seq += 1;
            let t0 = Instant::now();
            send(
                &mut host,
                &SocketGridOut { sequence: seq, rows: side as u32, cols: side as u32, values: &grid },
                &mut outb,
            );
            assert!(recv(&mut host, &mut inb, false), "the partner hung up");
            let ack: u64 = postcard::from_bytes(&inb).expect("decode");
            assert_eq!(ack, seq);
            if i >= 2 {
                let _ = h.record(t0.elapsed().as_nanos() as u64);
            }
        }
        out.push(h);
    }
    drop(host);
    let _ = partner.join();
    out
}

// ----- the picture -----

/// Hand-over time (p50) against grid cells, log-log, both paths.
fn plot(path: &std::path::Path, sides: &[usize], zero_copy: &[f64], socket: &[f64]) -> Result<(), String> {
    let cells: Vec<f64> = sides.iter().map(|&s| ((s * s) as f64).log10()).collect();
    let all: Vec<f64> = zero_copy.iter().chain(socket).map(|v| v.max(1e-3).log10()).collect();
    let (x0, x1) = (cells[0].floor(), cells[cells.len() - 1].ceil());
    let (y0, y1) =
        (all.iter().copied().fold(f64::MAX, f64::min).floor(), all.iter().copied().fold(f64::MIN, f64::max).ceil());
    let decades = |lo: f64, hi: f64| -> Vec<f64> { (lo as i32..=hi as i32).map(f64::from).collect() };
    let (xa, ya) = (Ticked::with_ticks(x0, x1, decades(x0, x1)), Ticked::with_ticks(y0, y1, decades(y0, y1)));
    let series = [
        ("covrank zero-copy (iceoryx2 grids stream)", colors::BLUE, zero_copy),
        ("Unix socket + postcard", colors::RED, socket),
    ];
    let entries: Vec<Entry> = series.iter().map(|(name, c, _)| Entry::new(Key::Line(*c), *name)).collect();
    let (w, h) = (760u32, 520u32);
    figure::save(path, w, h, |root| {
        figure::write(root, "Grid hand-over round trip against grid size (p50)", Label::new(17.0), (72, 6))?;
        let legend_y = h as i32 - figure::LEGEND_ROW as i32 - 6;
        let plot = root.clone().shrink((0, 30), (w, h - 30 - figure::LEGEND_ROW - 12));
        let mut chart = ChartBuilder::on(&plot)
            .margin_top(8)
            .margin_right(20)
            .x_label_area_size(48)
            .y_label_area_size(84)
            .build_cartesian_2d(xa.clone(), ya.clone())?;
        figure::axes(&plot, &mut chart, Some(colors::LIGHT))?;
        // the x title through the shared helper, decade labels as powers of ten
        let none = |a: &Ticked| Ticked::with_ticks(a.range().start, a.range().end, Vec::new());
        figure::label_axes(&plot, &chart, Some((&none(&xa), "grid cells (log scale)")), None)?;
        let (bx, by) = plot.get_base_pixel();
        for &v in xa.ticks() {
            let (px, py) = chart.backend_coord(&(v, y0));
            figure::write(&plot, &format!("1e{v}"), Label::new(13.0).at(0.5, 0.0), (px - bx, py - by + 7))?;
        }
        let mut widest = 0;
        for &v in ya.ticks() {
            let (px, py) = chart.backend_coord(&(x0, v));
            let label = if v >= 0.0 { format!("{}", 10f64.powf(v).round()) } else { format!("{}", 10f64.powf(v)) };
            widest = widest.max(figure::text_size(&label, 13.0)?.0 as i32);
            figure::write(&plot, &label, Label::new(13.0).at(1.0, 0.5), (px - bx - 8, py - by))?;
        }
        let title = "round trip, µs (log scale)";
        let (left, top) = chart.backend_coord(&(x0, y1));
        let (_, bottom) = chart.backend_coord(&(x0, y0));
        let th = figure::text_size(title, 14.0)?.1 as i32;
        let at = (left - bx - 14 - widest - th, (top + bottom) / 2 - by);
        figure::write(&plot, title, Label::new(14.0).at(0.5, 0.0).upwards(), at)?;
        for (_, c, values) in &series {
            let pts: Vec<(f64, f64)> =
                cells.iter().zip(values.iter()).map(|(&x, &y)| (x, y.max(1e-3).log10())).collect();
            let color = figure::rgb(*c);
            chart.draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?;
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
        }
        figure::legend(root, (72, legend_y), w - 90, None, &entries)?;
        Ok(())
    })
    .map_err(|e| e.to_string())
}

fn main() {
    let scale: usize = std::env::var("COVRANK_SOCKET_ITERS").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
    let pid = std::process::id();
    println!("| event -> ranking + coverage round trip, 512^2, 1 000 obs | samples | p50 µs | p99 µs | p99.9 µs |");
    println!("|---|---|---|---|---|");
    let row = |name: &str, h: &Histogram<u64>| {
        println!("| {name} | {} | {:.1} | {:.1} | {:.1} |", h.len(), us(h, 0.5), us(h, 0.99), us(h, 0.999));
    };
    let (iters, warmup) = (3_000 * scale, 300);
    let inst = format!("bench-sock-spin-{pid}");
    row("covrank iceoryx2, spin", &covrank_round_trips(&inst, true, iters, warmup));
    remove_shm_files(&inst);
    row("Unix socket + postcard, busy-polled", &socket_round_trips(true, iters, warmup));
    let inst = format!("bench-sock-sleep-{pid}");
    row("covrank iceoryx2, sleep", &covrank_round_trips(&inst, false, iters / 3, warmup / 3));
    remove_shm_files(&inst);
    row("Unix socket + postcard, blocking", &socket_round_trips(false, iters / 3, warmup / 3));

    let sides = [64usize, 128, 256, 512, 1024, 2048, 4096];
    let n = move |side: usize| ((1usize << 26) / (side * side)).clamp(10, 2_000) * scale;
    let inst = format!("bench-sock-grid-{pid}");
    let zc = covrank_handover(&inst, &sides, &n);
    remove_shm_files(&inst);
    let so = socket_handover(&sides, &n);
    println!();
    println!(
        "| grid | cells | MB | samples | covrank zero-copy p50 µs | socket + postcard p50 µs | socket / zero-copy |"
    );
    println!("|---|---|---|---|---|---|---|");
    let (mut zp, mut sp) = (Vec::new(), Vec::new());
    for ((side, a), b) in sides.iter().zip(&zc).zip(&so) {
        let (x, y) = (us(a, 0.5), us(b, 0.5));
        println!(
            "| {side}^2 | {} | {:.2} | {} | {x:.1} | {y:.1} | {:.1} |",
            side * side,
            (side * side * 4) as f64 / 1e6,
            a.len(),
            y / x
        );
        zp.push(x);
        sp.push(y);
    }
    let dir =
        std::env::var_os("COVRANK_BENCH_OUT").map_or_else(|| PathBuf::from(env!("CARGO_TARGET_TMPDIR")), PathBuf::from);
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join("socket_grid_handover.png");
    match plot(&path, &sides, &zp, &sp) {
        Ok(()) => println!("\nplot: {}", path.display()),
        Err(e) => eprintln!("plot {}: {e}", path.display()),
    }
}
