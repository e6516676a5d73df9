//! `covrank experiment fig11`: the paper's Fig. 11 (section V) on covrank's engine.
//!
//! One fine synthetic site (0.1 m cells, the paper's finest resolution) is downsampled by the
//! factors k of the plan (up to 8 m cells, the paper's coarsest). At every k:
//!
//! * **(a)** the median time to initialise one overlay (viewshed + quality + field of view, the
//!   paper's section IV-B) and to compute one contribution c(o, M) against a coverage matrix,
//!   for a Navcam panorama (r2 = 9 m) and a Pancam frame (16 deg, r2 = 25 m), over several
//!   observer positions near the centre of the site;
//! * **(b)** the median time to rank a set of M requested observations against the pending
//!   matrix P (their M contributions and the sort, overlays given: the paper's Fig. 10), and the
//!   time to build the whole engine for the set from scratch (overlays included);
//! * **(c)** the ranking quality: N random problem sets, each of `planned` observations already
//!   in the plan (they make P) and M requested ones of random instruments (Navcam panorama and
//!   frame, Pancam, Mini-TES, Hazcam), positions and azimuths. Each set is ranked at every k; the
//!   contributions are correlated with those at the finest k (Spearman's rho, Kendall's tau-b)
//!   and the top picks compared; means over the sets.
//!
//! Files in the output directory: `fig11a.csv`, `fig11b.csv`, `fig11c.csv`, `fig11c_sets.csv`
//! (one row per set and k) and `fig11a.svg`, `fig11b.svg`, `fig11c.svg`. The problem sets and
//! everything in `fig11c*.csv` are deterministic given `--seed`; the times are measurements.

mod stats;
mod svg;

use std::fmt::Write as _;
use std::hint::black_box;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use covrank_component::engine::coverage::{contribution, max_into};
use covrank_component::engine::instrument::Instrument;
use covrank_component::engine::overlay::{Overlay, OverlayBuilder};
use covrank_component::engine::terrain::downsample;
use covrank_component::engine::terrain::synthetic::SyntheticSite;
use covrank_component::engine::visibility::{SightOrigin, SweepViewshed, Viewshed, ViewshedRequest};
use covrank_component::engine::{CoverageEngine, EngineConfig, Event, Grid, ObsId, ObservationSpec, Point2};
use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use svg::{Axis, Chart, Corner, Series};

/// Arguments of `covrank experiment`.
#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    /// which experiment
    #[command(subcommand)]
    pub which: Which,
}

/// The experiments.
#[derive(Debug, clap::Subcommand)]
pub enum Which {
    /// The paper's Fig. 11: overlay, contribution and ranking times and ranking quality versus
    /// resolution.
    Fig11(Fig11Args),
}

/// Arguments of `covrank experiment fig11`.
#[derive(Debug, clap::Args)]
pub struct Fig11Args {
    /// output directory (created if missing)
    #[arg(long, default_value = "covrank-experiment")]
    pub out: PathBuf,
    /// number of random problem sets (default 10; 3 with --quick)
    #[arg(long)]
    pub sets: Option<usize>,
    /// requested observations per set (default 10; 5 with --quick)
    #[arg(long)]
    pub observations: Option<usize>,
    /// observations already in the plan per set (they make the pending matrix P)
    #[arg(long, default_value_t = 3)]
    pub planned: usize,
    /// seed of the site and the problem sets
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// a small, fast run: a 40 m site, five resolutions, short timings
    #[arg(long)]
    pub quick: bool,
}

/// Runs `covrank experiment`.
pub fn run(args: &ExperimentArgs) -> anyhow::Result<()> {
    match &args.which {
        Which::Fig11(a) => fig11(a),
    }
}

/// Finest cell size, metres (the paper's 0.1 m per pixel).
const FINE_CELL: f64 = 0.1;

/// What one run measures.
#[derive(Debug, Clone)]
struct Plan {
    /// side of the square site, fine cells
    side_cells: usize,
    /// downsampling factors, the first 1
    ks: Vec<usize>,
    sets: usize,
    observations: usize,
    planned: usize,
    seed: u64,
    /// wall time spent on one timing point
    budget: Duration,
    /// at least this many samples per timing point
    min_samples: usize,
    /// observer positions per timing point of (a)
    positions: usize,
}

impl Plan {
    fn new(a: &Fig11Args) -> anyhow::Result<Self> {
        let (sets, observations) = if a.quick { (3, 5) } else { (10, 10) };
        let sets = a.sets.unwrap_or(sets);
        let observations = a.observations.unwrap_or(observations);
        if !(1..=1000).contains(&sets) {
            bail!("--sets {sets}: give 1 to 1000 problem sets");
        }
        if !(2..=1000).contains(&observations) {
            bail!("--observations {observations}: a ranking needs 2 to 1000 observations");
        }
        if a.planned > 1000 {
            bail!("--planned {}: give at most 1000 planned observations", a.planned);
        }
        Ok(if a.quick {
            Plan {
                side_cells: 400,
                ks: vec![1, 2, 4, 10, 40],
                sets,
                observations,
                planned: a.planned,
                seed: a.seed,
                budget: Duration::from_millis(4),
                min_samples: 3,
                positions: 3,
            }
        } else {
            Plan {
                side_cells: 800,
                ks: vec![1, 2, 4, 5, 8, 10, 16, 20, 40, 80],
                sets,
                observations,
                planned: a.planned,
                seed: a.seed,
                budget: Duration::from_millis(400),
                min_samples: 9,
                positions: 8,
            }
        })
    }

    fn side_m(&self) -> f64 {
        self.side_cells as f64 * FINE_CELL
    }
}

/// The median time per call of `f`, in seconds, and the number of samples. Each sample times a
/// batch of calls long enough (>= 20 us) for the clock's resolution not to matter; samples are
/// taken until both `min_samples` and `budget` are reached. `f(i)` gets a running call index.
fn measure(budget: Duration, min_samples: usize, mut f: impl FnMut(usize)) -> (f64, usize) {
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

/// The working terrain of every k, and the instruments.
struct Site {
    /// (k, working terrain) in the plan's order
    grids: Vec<(usize, Grid<f32>)>,
    /// the site spec, for the record
    spec: String,
}

fn site(plan: &Plan) -> anyhow::Result<Site> {
    let spec = format!("synthetic:craters?seed={}&size={}&cell={FINE_CELL}", plan.seed, plan.side_cells);
    let fine = SyntheticSite::parse(&spec).context("the experiment's site")?.generate();
    let mut grids = Vec::new();
    for &k in &plan.ks {
        grids.push((k, downsample(&fine, k).with_context(|| format!("downsampling by {k}"))?));
    }
    Ok(Site { grids, spec })
}

fn cell_m(k: usize) -> f64 {
    FINE_CELL * k as f64
}

/// The instruments of the problem sets (the engine's presets, minus the 0.8 m contact
/// instrument, which no grid coarser than 0.4 m can represent).
fn instruments() -> Vec<Instrument> {
    vec![
        Instrument::navcam(),
        Instrument::navcam_frame(),
        Instrument::pancam(),
        Instrument::mini_tes(),
        Instrument::hazcam(),
    ]
}

// ----- (a) -----

#[derive(Debug, Clone)]
struct RowA {
    k: usize,
    instrument: String,
    block_cells: f64,
    init_s: f64,
    contribution_s: f64,
    init_samples: usize,
    contribution_samples: usize,
    /// share of the in-range cells the sweep answered with the exact O(n) R3 test
    exact_fraction: f64,
}

/// The share of in-range cells that the sweep viewshed answers with its exact R3 fallback, over
/// the overlays of `ins` at `positions` (it explains how overlay time grows with the radius).
fn exact_fraction(terrain: &Grid<f32>, ins: &Instrument, positions: &[(Point2, f64)]) -> f64 {
    let mut v = SweepViewshed::new();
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
fn central_positions(plan: &Plan, n: usize, rng: &mut ChaCha8Rng) -> Vec<(Point2, f64)> {
    let (c, h) = (plan.side_m() / 2.0, plan.side_m() / 8.0);
    (0..n)
        .map(|_| {
            let p = Point2::new(c + rng.random_range(-h..h), c + rng.random_range(-h..h));
            (p, rng.random_range(0.0..360.0))
        })
        .collect()
}

fn fig11a(plan: &Plan, site: &Site, bar: &ProgressBar) -> Vec<RowA> {
    let mut rng = ChaCha8Rng::seed_from_u64(plan.seed ^ 0xA11A);
    let positions = central_positions(plan, plan.positions, &mut rng);
    // M: the coverage of six Navcam panoramas around the centre
    let cover = central_positions(plan, 6, &mut rng);
    let mut rows = Vec::new();
    for (k, terrain) in &site.grids {
        let g = *terrain.geometry();
        let priority = Grid::filled(g, 1.0f32);
        let mut builder = OverlayBuilder::new(SweepViewshed::new());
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

// ----- (b) and (c) -----

/// One random observation.
#[derive(Debug, Clone)]
struct Obs {
    instrument: u16,
    position: Point2,
    azimuth_deg: f64,
}

/// One problem set: planned observations (they make P) and requested ones (ranked).
#[derive(Debug, Clone)]
struct ProblemSet {
    planned: Vec<Obs>,
    requested: Vec<Obs>,
}

fn problem_sets(plan: &Plan) -> Vec<ProblemSet> {
    let mut rng = ChaCha8Rng::seed_from_u64(plan.seed ^ 0xC11C);
    let n_ins = instruments().len() as u16;
    let side = plan.side_m();
    let obs = |rng: &mut ChaCha8Rng| Obs {
        instrument: rng.random_range(0..n_ins),
        // a metre away from the edges: the observer's cell exists at every k
        position: Point2::new(rng.random_range(1.0..side - 1.0), rng.random_range(1.0..side - 1.0)),
        azimuth_deg: rng.random_range(0.0..360.0),
    };
    (0..plan.sets)
        .map(|_| ProblemSet {
            planned: (0..plan.planned).map(|_| obs(&mut rng)).collect(),
            requested: (0..plan.observations).map(|_| obs(&mut rng)).collect(),
        })
        .collect()
}

/// Id of planned observation i (requested ones are 0 .. M).
const PLANNED_ID0: ObsId = 1_000_000;

fn spec(id: ObsId, o: &Obs) -> Event {
    Event::Add(ObservationSpec {
        id,
        instrument: o.instrument,
        position: o.position,
        azimuth_deg: o.azimuth_deg,
        cost: 1.0,
    })
}

/// The engine of one set at one resolution: planned observations added and scheduled, requested
/// ones added.
fn build(terrain: &Grid<f32>, set: &ProblemSet) -> anyhow::Result<CoverageEngine> {
    let priority = Grid::filled(*terrain.geometry(), 1.0f32);
    let mut e = CoverageEngine::new(terrain.clone(), priority, instruments(), EngineConfig::default())?;
    for (i, o) in set.planned.iter().enumerate() {
        let id = PLANNED_ID0 + i as ObsId;
        e.apply(&spec(id, o))?;
        e.apply(&Event::Schedule(id))?;
    }
    for (i, o) in set.requested.iter().enumerate() {
        e.apply(&spec(i as ObsId, o))?;
    }
    Ok(e)
}

/// The paper's Fig. 10 on given overlays: c(o, P) for each requested observation, sorted
/// highest first (ties by id).
fn rank(overlays: &[Overlay], p: &Grid<f32>) -> Vec<(f64, usize)> {
    let mut v: Vec<(f64, usize)> = overlays.iter().enumerate().map(|(i, o)| (contribution(o, p), i)).collect();
    v.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    v
}

/// One set ranked at one k.
#[derive(Debug, Clone)]
struct SetResult {
    /// c(o, P) of requested observation i
    contributions: Vec<f64>,
    top: ObsId,
    build_s: f64,
    rank_s: f64,
}

fn run_set(plan: &Plan, terrain: &Grid<f32>, set: &ProblemSet) -> anyhow::Result<SetResult> {
    let t = Instant::now();
    let engine = build(terrain, set)?;
    let top = engine.requested_ranking().next().map(|e| e.id).context("the ranking is empty")?;
    let build_s = t.elapsed().as_secs_f64();
    let mut contributions = vec![f64::NAN; set.requested.len()];
    let mut overlays = Vec::with_capacity(set.requested.len());
    for (i, c) in contributions.iter_mut().enumerate() {
        *c = engine.contribution(i as ObsId).context("a requested observation is missing")?;
        overlays.push(engine.overlay(i as ObsId).context("a requested observation is missing")?.clone());
    }
    // the engine's ranking and the Fig. 10 loop agree (same contributions, same order)
    let fig10 = rank(&overlays, engine.pending_matrix());
    if fig10.first().map(|x| x.1 as ObsId) != Some(top) {
        bail!("the engine's top pick {top} differs from a direct ranking's {:?}", fig10.first());
    }
    let (rank_s, _) = measure(plan.budget / 4, plan.min_samples, |_| {
        black_box(rank(&overlays, engine.pending_matrix()));
    });
    Ok(SetResult { contributions, top, build_s, rank_s })
}

// ----- output -----

fn write_file(dir: &Path, name: &str, text: &str) -> anyhow::Result<()> {
    let path = dir.join(name);
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
}

fn bar(len: u64, what: &str) -> ProgressBar {
    let b = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template("{msg:>28} [{bar:32}] {pos}/{len} {elapsed_precise}") {
        b.set_style(style.progress_chars("=> "));
    }
    b.set_message(what.to_string());
    b
}

/// Per-k aggregate of (b) and (c).
#[derive(Debug, Clone)]
struct RowBC {
    k: usize,
    rank_s: f64,
    build_s: f64,
    spearman: f64,
    spearman_min: f64,
    kendall: f64,
    kendall_min: f64,
    top_agreement: f64,
}

fn fig11(a: &Fig11Args) -> anyhow::Result<()> {
    let plan = Plan::new(a)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let started = Instant::now();
    let site = site(&plan)?;
    tracing::info!(site = %site.spec, "site generated");

    let b = bar((site.grids.len() * 2) as u64, "(a) overlay, contribution");
    let rows_a = fig11a(&plan, &site, &b);
    b.finish_and_clear();

    let sets = problem_sets(&plan);
    let b = bar((site.grids.len() * sets.len()) as u64, "(b, c) ranking problem sets");
    // results[ki][s]
    let mut results: Vec<Vec<SetResult>> = Vec::new();
    for (k, terrain) in &site.grids {
        let mut at_k = Vec::new();
        for (s, set) in sets.iter().enumerate() {
            at_k.push(run_set(&plan, terrain, set).with_context(|| format!("set {s} at k = {k}"))?);
            b.inc(1);
        }
        results.push(at_k);
    }
    b.finish_and_clear();

    let mut sets_csv = String::from("set,k,cell_m,spearman,kendall_tau_b,top_finest,top,build_ms,rank_us\n");
    let mut rows_bc = Vec::new();
    for ((k, _), at_k) in site.grids.iter().zip(&results) {
        let (mut rho, mut tau, mut agree) = (Vec::new(), Vec::new(), 0usize);
        for (s, r) in at_k.iter().enumerate() {
            let finest = &results[0][s];
            let (sp, kt) = (
                stats::spearman(&finest.contributions, &r.contributions),
                stats::kendall_tau_b(&finest.contributions, &r.contributions),
            );
            rho.push(sp);
            tau.push(kt);
            agree += usize::from(finest.top == r.top);
            let _ = writeln!(
                sets_csv,
                "{s},{k},{},{sp:.6},{kt:.6},{},{},{:.6},{:.6}",
                cell_m(*k),
                finest.top,
                r.top,
                r.build_s * 1e3,
                r.rank_s * 1e6
            );
        }
        let fold_min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        rows_bc.push(RowBC {
            k: *k,
            rank_s: stats::median(&at_k.iter().map(|r| r.rank_s).collect::<Vec<_>>()),
            build_s: stats::median(&at_k.iter().map(|r| r.build_s).collect::<Vec<_>>()),
            spearman: stats::mean(&rho),
            spearman_min: fold_min(&rho),
            kendall: stats::mean(&tau),
            kendall_min: fold_min(&tau),
            top_agreement: agree as f64 / at_k.len() as f64,
        });
    }

    // CSV
    let mut csv_a = String::from(
        "k,cell_m,instrument,block_cells,init_median_us,contribution_median_us,init_samples,contribution_samples,\
         exact_r3_fraction\n",
    );
    for r in &rows_a {
        let _ = writeln!(
            csv_a,
            "{},{},{},{:.1},{:.3},{:.4},{},{},{:.5}",
            r.k,
            cell_m(r.k),
            r.instrument,
            r.block_cells,
            r.init_s * 1e6,
            r.contribution_s * 1e6,
            r.init_samples,
            r.contribution_samples,
            r.exact_fraction
        );
    }
    let mut csv_b = String::from("k,cell_m,observations,planned,sets,rank_median_us,build_median_ms\n");
    let mut csv_c = String::from(
        "k,cell_m,observations,sets,spearman_mean,spearman_min,kendall_tau_b_mean,kendall_tau_b_min,top_agreement\n",
    );
    for r in &rows_bc {
        let _ = writeln!(
            csv_b,
            "{},{},{},{},{},{:.4},{:.4}",
            r.k,
            cell_m(r.k),
            plan.observations,
            plan.planned,
            plan.sets,
            r.rank_s * 1e6,
            r.build_s * 1e3
        );
        let _ = writeln!(
            csv_c,
            "{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6}",
            r.k,
            cell_m(r.k),
            plan.observations,
            plan.sets,
            r.spearman,
            r.spearman_min,
            r.kendall,
            r.kendall_min,
            r.top_agreement
        );
    }
    write_file(&a.out, "fig11a.csv", &csv_a)?;
    write_file(&a.out, "fig11b.csv", &csv_b)?;
    write_file(&a.out, "fig11c.csv", &csv_c)?;
    write_file(&a.out, "fig11c_sets.csv", &sets_csv)?;

    // plots
    let x_axis = || Axis { label: "cell size (m per pixel)".into(), log: true, range: None };
    let series_a = |ins: &str, f: fn(&RowA) -> f64, what: &str, dashed: bool| Series {
        name: format!("{what}, {ins}"),
        points: rows_a.iter().filter(|r| r.instrument == ins).map(|r| (cell_m(r.k), f(r) * 1e3)).collect(),
        dashed,
    };
    let chart_a = Chart {
        title: "Fig. 11 (a): one observation vs resolution".into(),
        x: x_axis(),
        y: Axis { label: "median time (ms)".into(), log: true, range: None },
        series: vec![
            series_a("navcam", |r| r.init_s, "overlay init", false),
            series_a("pancam", |r| r.init_s, "overlay init", false),
            series_a("navcam", |r| r.contribution_s, "contribution", true),
            series_a("pancam", |r| r.contribution_s, "contribution", true),
        ],
        legend: Corner::TopRight,
    };
    let chart_b = Chart {
        title: format!("Fig. 11 (b): ranking {} observations vs resolution", plan.observations),
        x: x_axis(),
        y: Axis { label: "median time (ms)".into(), log: true, range: None },
        series: vec![
            Series {
                name: "rank (contributions + sort)".into(),
                points: rows_bc.iter().map(|r| (cell_m(r.k), r.rank_s * 1e3)).collect(),
                dashed: false,
            },
            Series {
                name: format!("build engine ({} overlays + rank)", plan.observations + plan.planned),
                points: rows_bc.iter().map(|r| (cell_m(r.k), r.build_s * 1e3)).collect(),
                dashed: true,
            },
        ],
        legend: Corner::TopRight,
    };
    let y_lo = rows_bc.iter().map(|r| r.kendall.min(r.spearman).min(r.top_agreement)).fold(0.0f64, f64::min);
    let chart_c = Chart {
        title: format!("Fig. 11 (c): ranking vs finest (0.1 m), mean of {} sets of {}", plan.sets, plan.observations),
        x: x_axis(),
        y: Axis { label: "correlation with the 0.1 m ranking".into(), log: false, range: Some((y_lo - 0.05, 1.05)) },
        series: vec![
            Series {
                name: "Spearman rho".into(),
                points: rows_bc.iter().map(|r| (cell_m(r.k), r.spearman)).collect(),
                dashed: false,
            },
            Series {
                name: "Kendall tau-b".into(),
                points: rows_bc.iter().map(|r| (cell_m(r.k), r.kendall)).collect(),
                dashed: false,
            },
            Series {
                name: "top pick agrees (fraction)".into(),
                points: rows_bc.iter().map(|r| (cell_m(r.k), r.top_agreement)).collect(),
                dashed: true,
            },
        ],
        legend: Corner::BottomLeft,
    };
    write_file(&a.out, "fig11a.svg", &chart_a.to_svg())?;
    write_file(&a.out, "fig11b.svg", &chart_b.to_svg())?;
    write_file(&a.out, "fig11c.svg", &chart_c.to_svg())?;

    // summary
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "Fig. 11 on {} ({} m square), {} sets of {} requested + {} planned observations, seed {}",
        site.spec,
        plan.side_m(),
        plan.sets,
        plan.observations,
        plan.planned,
        plan.seed
    )?;
    writeln!(
        out,
        "{:>3} {:>6} {:>9} {:>10} {:>10} {:>10} {:>10} {:>10} {:>7} {:>7} {:>5}",
        "k", "cell", "cells", "init nav", "init pan", "contr nav", "rank", "build", "rho", "tau", "top"
    )?;
    writeln!(
        out,
        "{:>3} {:>6} {:>9} {:>10} {:>10} {:>10} {:>10} {:>10} {:>7} {:>7} {:>5}",
        "", "m", "", "ms", "ms", "us", "us", "ms", "", "", ""
    )?;
    for (r, g) in rows_bc.iter().zip(&site.grids) {
        let a_of = |ins: &str| rows_a.iter().find(|x| x.k == r.k && x.instrument == ins);
        let (nav, pan) = (a_of("navcam"), a_of("pancam"));
        writeln!(
            out,
            "{:>3} {:>6} {:>9} {:>10.4} {:>10.4} {:>10.3} {:>10.2} {:>10.3} {:>7.3} {:>7.3} {:>5.2}",
            r.k,
            cell_m(r.k),
            format!("{}x{}", g.1.rows(), g.1.cols()),
            nav.map_or(f64::NAN, |x| x.init_s * 1e3),
            pan.map_or(f64::NAN, |x| x.init_s * 1e3),
            nav.map_or(f64::NAN, |x| x.contribution_s * 1e6),
            r.rank_s * 1e6,
            r.build_s * 1e3,
            r.spearman,
            r.kendall,
            r.top_agreement
        )?;
    }
    writeln!(out, "wrote fig11{{a,b,c}}.csv, fig11c_sets.csv and fig11{{a,b,c}}.svg to {}", a.out.display())?;
    writeln!(out, "total {:.1} s", started.elapsed().as_secs_f64())?;
    Ok(())
}
