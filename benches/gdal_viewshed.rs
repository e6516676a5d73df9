//! covrank's production viewshed against GDAL's `ViewshedGenerate`, in one run, on the same
//! DEMs and observers: time per observer and agreement with the exact R3 reference.
//!
//! GDAL runs in process in a Python worker (`benches/gdal_viewshed.py`, GDAL's own Python
//! bindings; only the `ViewshedGenerate` call is timed, into GDAL's in-memory driver, cell mode
//! Edge). covrank's `ProductionViewshed` answers the cells within range (the bounding box of the
//! range circle, or the whole DEM when unlimited), as the engine asks it, on one thread (GDAL's
//! viewshed runs on one) and on two (its sectors in parallel; the answers are checked equal to
//! the one-thread answers). Rounds alternate: each round times every observer once with covrank
//! on one thread, once on two, then once with GDAL, so all see the same machine; each ratio
//! column gives the median ratio over rounds and its spread (p10 - p90; min - max). A row runs at
//! least `COVRANK_GDAL_ROUNDS` (15) rounds and for at least `COVRANK_GDAL_SECONDS` (2) seconds:
//! a small DEM's round takes a few milliseconds, less than the VM's slow spells.
//!
//! Terrains: the real DEMs of `tests/data` (GeoTIFF, read by both tools from the same file), and
//! a rover-scale site (`synthetic:craters?seed=7&size=1024&cell=0.25`, written as GeoTIFF).
//! Observers: 8 per DEM at seeded cells of known ground, mast 1.5 m, target height 0, no
//! curvature. Radii: 100 cells and unlimited.
//!
//! Agreement: the share of cells within range on which the tool's visible / hidden answer equals
//! R3's (R3 is the exact reference: sight lines against the terrain interpolated linearly along
//! grid lines).
//!
//! `cargo bench --bench gdal_viewshed` prints a markdown table; it prints a message and stops
//! when GDAL's Python bindings (`python3-gdal`) are not installed. `COVRANK_GDAL_ONLY` (for
//! profiling) keeps the rows whose DEM name or radius (`100`, `unlimited`) contains each of its
//! comma-separated words, and `COVRANK_GDAL_AGREEMENT=0` skips the agreement (R3 over every cell:
//! the longest part of a run).
#![allow(clippy::print_stdout)]

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{ChildStdin, ChildStdout, Command, Stdio};
use std::time::Instant;

use covrank_component::engine::Threads;
use covrank_component::engine::grid::{CellWindow, Grid};
use covrank_component::engine::math::Point2;
use covrank_component::engine::terrain::{SyntheticSite, read_geotiff, write_geotiff_f32};
use covrank_component::engine::visibility::{ProductionViewshed, ReferenceR3, SightOrigin, Viewshed, ViewshedRequest};

const MAST: f64 = 1.5;
const OBSERVERS: usize = 8;

/// GDAL's Python worker.
struct Gdal {
    child: std::process::Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Gdal {
    /// Starts the worker with the first Python that has GDAL's bindings, if any.
    fn start() -> Option<Self> {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/gdal_viewshed.py");
        for python in ["python3", "/usr/bin/python3"] {
            let ok = Command::new(python)
                .args(["-c", "from osgeo import gdal"])
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
            if !ok {
                continue;
            }
            let mut child =
                Command::new(python).arg(&script).stdin(Stdio::piped()).stdout(Stdio::piped()).spawn().ok()?;
            let stdin = child.stdin.take()?;
            let stdout = BufReader::new(child.stdout.take()?);
            return Some(Self { child, stdin, stdout });
        }
        None
    }

    fn ask(&mut self, command: &str) -> String {
        writeln!(self.stdin, "{command}").expect("write to the GDAL worker");
        self.stdin.flush().expect("flush");
        let mut line = String::new();
        self.stdout.read_line(&mut line).expect("read from the GDAL worker");
        assert!(!line.is_empty() && !line.starts_with("error"), "GDAL worker: {command}: {line:?}");
        line.trim().to_owned()
    }

    /// Loads a DEM; returns GDAL's version.
    fn load(&mut self, dem: &Path) -> String {
        let answer = self.ask(&format!("load {}", dem.display()));
        answer.trim_start_matches("ok ").to_owned()
    }

    /// One viewshed from map point (x, y); returns the nanoseconds of the call.
    fn run(&mut self, p: &Point2, max_metres: f64, out: Option<&Path>) -> u64 {
        let out = out.map_or_else(|| "-".to_owned(), |p| p.display().to_string());
        let answer = self.ask(&format!("run {} {} {MAST} {max_metres} {out}", p.x, p.y));
        answer.parse().expect("nanoseconds")
    }
}

impl Drop for Gdal {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Seeded observer positions (cell centres of known ground, two cells in from the edges).
fn observers(t: &Grid<f32>, seed: u64) -> Vec<Point2> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let g = t.geometry();
    let mut out = Vec::new();
    while out.len() < OBSERVERS {
        let (r, c) = (rng.random_range(2..g.rows - 2), rng.random_range(2..g.cols - 2));
        if t.at(r, c).is_finite() {
            out.push(g.cell_center(r, c));
        }
    }
    out
}

fn request(t: &Grid<f32>, p: &Point2, radius: f64) -> ViewshedRequest {
    let origin = SightOrigin::standing_at(t, p, MAST).expect("observer over known ground");
    let mut req = ViewshedRequest {
        origin,
        target_height: 0.0,
        max_distance_cells: radius,
        window: CellWindow { row0: 0, col0: 0, rows: t.rows(), cols: t.cols() },
    };
    req.window = req.in_range_window().expect("the eye's own cell is in range");
    req
}

/// (cells compared, cells agreeing) between a tool's codes over the whole DEM and R3's codes
/// over `window`, on the cells R3 puts within range.
fn agreement(tool: &[u8], cols: usize, window: &CellWindow, r3: &[u8]) -> (usize, usize) {
    let (mut n, mut same) = (0, 0);
    for (k, &want) in r3.iter().enumerate() {
        if want > 1 {
            continue;
        }
        let (r, c) = (window.row0 + k / window.cols, window.col0 + k % window.cols);
        n += 1;
        same += usize::from(tool[r * cols + c] == want);
    }
    (n, same)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Row {
    name: String,
    cells: usize,
    radius: String,
    gdal_ms: f64,
    covrank_ms: f64,
    covrank2_ms: f64,
    ratios: Vec<f64>,
    ratios2: Vec<f64>,
    covrank_agree: f64,
    gdal_agree: f64,
}

/// One round of covrank's viewsheds, each call's nanoseconds pushed to `ns`; returns their sum.
fn time_covrank(
    v: &mut ProductionViewshed,
    t: &Grid<f32>,
    requests: &[ViewshedRequest],
    buffers: &mut [Vec<u8>],
    ns: &mut Vec<f64>,
) -> f64 {
    let mut round = 0.0;
    for (req, buf) in requests.iter().zip(buffers) {
        let t0 = Instant::now();
        v.compute(t, req, buf).expect("covrank");
        let dt = t0.elapsed().as_nanos() as f64;
        std::hint::black_box(&buf);
        round += dt;
        ns.push(dt);
    }
    round
}

/// "median (p10 - p90; min - max)" of ratios.
fn spread(ratios: &mut [f64]) -> String {
    let m = median(ratios); // (sorts)
    let at = |q: f64| ratios[((ratios.len() - 1) as f64 * q).round() as usize];
    format!("{m:.2} ({:.2} - {:.2}; {:.2} - {:.2})", at(0.1), at(0.9), at(0.0), at(1.0))
}

fn compare(
    gdal: &mut Gdal,
    name: &str,
    tif: &Path,
    radius: f64,
    (rounds, min_time): (usize, std::time::Duration),
    scratch: &Path,
) -> Row {
    let t = read_geotiff(tif).expect("DEM reads");
    let g = *t.geometry();
    let points = observers(&t, 17);
    let requests: Vec<_> = points.iter().map(|p| request(&t, p, radius)).collect();
    let max_metres = if radius.is_finite() { radius * g.cell_size } else { 0.0 };
    gdal.load(tif);

    // agreement with R3, once per observer
    let mut r3 = ReferenceR3::new();
    let mut fast = ProductionViewshed::new();
    let mut fast2 = ProductionViewshed::with_threads(Threads::count(2));
    let (mut n, mut same_covrank, mut same_gdal) = (0, 0, 0);
    let out = scratch.join("gdal.u8");
    let check = std::env::var("COVRANK_GDAL_AGREEMENT").map_or(true, |v| v != "0");
    for (p, req) in points.iter().zip(&requests).filter(|_| check) {
        let mut want = vec![0u8; req.window.len()];
        r3.compute(&t, req, &mut want).expect("R3");
        let mut got = vec![0u8; req.window.len()];
        fast.compute(&t, req, &mut got).expect("covrank");
        let mut got2 = vec![0u8; req.window.len()];
        fast2.compute(&t, req, &mut got2).expect("covrank on two threads");
        assert!(got == got2, "{name}: the two-thread answers differ from the one-thread answers");
        let mut full = vec![3u8; g.rows * g.cols];
        for (k, &v) in got.iter().enumerate() {
            full[(req.window.row0 + k / req.window.cols) * g.cols + req.window.col0 + k % req.window.cols] = v;
        }
        let (nn, s) = agreement(&full, g.cols, &req.window, &want);
        gdal.run(p, max_metres, Some(&out));
        let theirs = std::fs::read(&out).expect("GDAL's codes");
        let (_, sg) = agreement(&theirs, g.cols, &req.window, &want);
        (n, same_covrank, same_gdal) = (n + nn, same_covrank + s, same_gdal + sg);
    }

    // timing, alternated per round
    let mut buffers: Vec<Vec<u8>> = requests.iter().map(|r| vec![0u8; r.window.len()]).collect();
    let (mut covrank_ns, mut covrank2_ns, mut gdal_ns) = (Vec::new(), Vec::new(), Vec::new());
    let (mut ratios, mut ratios2) = (Vec::new(), Vec::new());
    let started = Instant::now();
    while ratios.len() < rounds || started.elapsed() < min_time {
        let c_round = time_covrank(&mut fast, &t, &requests, &mut buffers, &mut covrank_ns);
        let c2_round = time_covrank(&mut fast2, &t, &requests, &mut buffers, &mut covrank2_ns);
        let mut g_round = 0.0;
        for p in &points {
            let dt = gdal.run(p, max_metres, None) as f64;
            g_round += dt;
            gdal_ns.push(dt);
        }
        ratios.push(g_round / c_round);
        ratios2.push(g_round / c2_round);
    }
    Row {
        name: name.to_owned(),
        cells: g.rows * g.cols,
        radius: if radius.is_finite() { format!("{radius}") } else { "unlimited".to_owned() },
        gdal_ms: median(&mut gdal_ns) / 1e6,
        covrank_ms: median(&mut covrank_ns) / 1e6,
        covrank2_ms: median(&mut covrank2_ns) / 1e6,
        ratios,
        ratios2,
        covrank_agree: 100.0 * same_covrank as f64 / n as f64,
        gdal_agree: 100.0 * same_gdal as f64 / n as f64,
    }
}

fn main() {
    let Some(mut gdal) = Gdal::start() else {
        println!("GDAL's Python bindings (python3-gdal) are not installed: nothing to compare against");
        return;
    };
    let rounds: usize = std::env::var("COVRANK_GDAL_ROUNDS").ok().and_then(|v| v.parse().ok()).unwrap_or(15);
    let seconds: f64 = std::env::var("COVRANK_GDAL_SECONDS").ok().and_then(|v| v.parse().ok()).unwrap_or(2.0);
    let min_time = std::time::Duration::from_secs_f64(seconds.max(0.0));
    let scratch = std::env::temp_dir().join(format!("covrank-gdal-viewshed-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).expect("scratch dir");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let mut dems: Vec<(String, PathBuf)> = ["volcano_maungawhau_10m", "bci_bei_elev_5m", "jacksboro_tm_90m_330x330"]
        .iter()
        .map(|n| (format!("{n}.tif"), data.join(format!("{n}.tif"))))
        .collect();
    let rover_spec = "synthetic:craters?seed=7&size=1024&cell=0.25";
    let rover = scratch.join("rover.tif");
    let site = SyntheticSite::parse(rover_spec).expect("site spec");
    write_geotiff_f32(&rover, &site.generate()).expect("write the rover site");
    dems.push((format!("rover site ({rover_spec})"), rover));

    let version = gdal.load(&dems[0].1);
    println!("GDAL {version} ViewshedGenerate (in process, Python bindings) against covrank's ProductionViewshed;");
    println!(
        "{OBSERVERS} observers per DEM, mast {MAST} m, target 0 m; alternated rounds per row: at least {rounds} and \
         {seconds} s\n"
    );
    println!(
        "| DEM | cells | radius (cells) | GDAL ms / observer | covrank ms / observer, 1 thread | 2 threads | \
         GDAL / covrank, 1 thread: median over rounds (p10 - p90; min - max) | 2 threads | rounds | agreement with R3: covrank | GDAL |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let only = std::env::var("COVRANK_GDAL_ONLY").unwrap_or_default();
    for (name, tif) in &dems {
        for radius in [100.0, f64::INFINITY] {
            let label = if radius.is_finite() { format!("{name} {radius}") } else { format!("{name} unlimited") };
            if !only.split(',').filter(|w| !w.is_empty()).all(|w| label.contains(w)) {
                continue;
            }
            let mut row = compare(&mut gdal, name, tif, radius, (rounds, min_time), &scratch);
            println!(
                "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {} | {} | {} | {:.3} % | {:.3} % |",
                row.name,
                row.cells,
                row.radius,
                row.gdal_ms,
                row.covrank_ms,
                row.covrank2_ms,
                spread(&mut row.ratios),
                spread(&mut row.ratios2),
                row.ratios.len(),
                row.covrank_agree,
                row.gdal_agree
            );
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
}
