//! `covrank demo`: the example host planning a rover mission against the coverage-ranking
//! service, with pictures, a timeline and a summary; `--compare` runs the same missions with
//! baseline choice rules.
//!
//! Transport: the demo writes the site's a priori map and priorities as raw `.f32` + `.json`
//! next to a `service.toml` (terrain, priority, instruments, no observations) in `<out>/site`,
//! starts `covrank serve --scenario <that> --prefix demo<pid> --top-k 64 --seed <seed>` as a
//! child, connects an `IpcRanker`, and at the end stops the child with SIGTERM (killing it after
//! 5 s) and removes the /dev/shm files of its own prefix. `--in-process` skips the child;
//! `--compare` and the true-terrain scoring always run in process. The service and in-process
//! runs are identical for the same seed (`tests/demo_service.rs` checks it).

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use covrank_host_example::contract::{EngineConfig, ShedMode};
use covrank_host_example::ipc::IpcRanker;
use covrank_host_example::planner::{PickRule, PlannerConfig, Strategy};
use covrank_host_example::rover::Surprises;
use covrank_host_example::run::{MissionLog, in_process_ranker, run_mission, true_coverage};
use covrank_host_example::site::{Site, SiteSize, builtin};
use covrank_host_example::{CoverageRanker, pictures};

/// `--pick`
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum PickArg {
    /// contribution per second of mission time
    PerTime,
    /// highest contribution
    Top,
    /// the service's probabilistic suggestion to add, the bottom entry to shed
    Probabilistic,
    /// the paper's probabilistic rule for both adding and shedding
    Paper,
}

/// Arguments of `covrank demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// A scenario file (TOML/JSON) instead of the built-in site: its terrain is the truth, the
    /// a priori map is it smoothed; its observations (all requested) are the candidates.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Output folder for pictures, timeline and summary.
    #[arg(long, default_value = "covrank-demo")]
    pub out: PathBuf,
    /// Also run the baselines (priority order, nearest first, random) over several seeds.
    #[arg(long)]
    pub compare: bool,
    /// Number of seeds for --compare (at least 1).
    #[arg(long, default_value_t = 5, value_parser = crate::at_least_one::<u64>)]
    pub seeds: u64,
    /// Seed of the built-in site and of the surprises.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run the ranker in this process instead of over iceoryx2 with a `covrank serve` child
    /// process (the comparison runs are always in-process).
    #[arg(long)]
    pub in_process: bool,
    /// A small, short built-in mission (64 x 64 cells, 20 candidates, 1.5 h).
    #[arg(long)]
    pub quick: bool,
    /// How the coverage planner picks from the service's ranking: per-time (contribution per
    /// second of mission time, the default), top (highest contribution), probabilistic (the
    /// service's probabilistic suggestion to add, the bottom entry to shed) or paper (the
    /// paper's probabilistic rule for both adding and shedding).
    #[arg(long, value_enum, default_value_t = PickArg::PerTime)]
    pub pick: PickArg,
    /// Rank pending observations by their true removal loss instead of the paper's c(o, E).
    #[arg(long)]
    pub removal_loss: bool,
}

/// The planner and engine knobs a run uses.
#[derive(Debug, Clone, Copy)]
struct Knobs {
    pick: PickRule,
    shed_mode: ShedMode,
}

fn in_process(
    site: &Site,
    terrain_is_truth: bool,
    seed: u64,
    shed_mode: ShedMode,
) -> anyhow::Result<Box<dyn CoverageRanker>> {
    let terrain = if terrain_is_truth { &site.truth } else { &site.a_priori };
    let config = EngineConfig { seed, shed_mode, ..EngineConfig::default() };
    Ok(Box::new(in_process_ranker(site, terrain, config, TOP_K)?))
}

/// Entries per ranking in the view (the service's K).
const TOP_K: usize = 64;

/// A `covrank serve` child process started by the demo.
struct ServiceChild {
    child: std::process::Child,
    prefix: String,
}

impl ServiceChild {
    /// Starts `covrank serve` (this executable) on `scenario` with a unique prefix.
    fn start(scenario: &Path, seed: u64, top_k: usize) -> anyhow::Result<Self> {
        let prefix = format!("demo{}", std::process::id());
        let exe = std::env::current_exe().context("locating the covrank executable")?;
        let child = std::process::Command::new(exe)
            .arg("serve")
            .arg("--scenario")
            .arg(scenario)
            .args(crate::serve_log_flags())
            .args(["--prefix", &prefix, "--top-k", &top_k.to_string(), "--seed", &seed.to_string()])
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .spawn()
            .context("starting `covrank serve`")?;
        Ok(Self { child, prefix })
    }

    /// Asks the service to stop (SIGTERM, so it removes its iceoryx2 resources) and waits; kills
    /// it after 5 s.
    fn stop(mut self) -> anyhow::Result<()> {
        let pid = self.child.id().to_string();
        let _ = std::process::Command::new("kill").args(["-TERM", &pid]).status();
        let mut exited = false;
        for _ in 0..250 {
            if self.child.try_wait()?.is_some() {
                exited = true;
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        if !exited {
            self.child.kill()?;
            self.child.wait()?;
        }
        // both sides are gone: remove the files iceoryx2 leaves under our prefix, ours only
        covrank_component::transport::remove_shm_files(&self.prefix);
        Ok(())
    }
}

impl Drop for ServiceChild {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Waiting for the service's answers: generous, a slow CI machine must not fail the demo.
const SERVICE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(20);

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let k = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

struct Outcome {
    log: MissionLog,
    true_score: f64,
    wall_s: f64,
}

fn run_one(site: &Site, strategy: Strategy, knobs: Knobs, seed: u64) -> anyhow::Result<Outcome> {
    let ranker = in_process(site, false, seed, knobs.shed_mode)?;
    run_with(ranker, site, strategy, knobs, seed)
}

fn run_with(
    mut ranker: Box<dyn CoverageRanker>,
    site: &Site,
    strategy: Strategy,
    knobs: Knobs,
    seed: u64,
) -> anyhow::Result<Outcome> {
    let pick = knobs.pick;
    let t0 = Instant::now();
    let config = PlannerConfig { strategy, pick, seed, ..PlannerConfig::default() };
    let log = run_mission(ranker.as_mut(), site, config, Surprises { seed, ..Surprises::default() })?;
    let mut truth = in_process(site, true, seed, ShedMode::Contribution)?;
    let true_score = true_coverage(truth.as_mut(), site, &log.executed)?;
    Ok(Outcome { log, true_score, wall_s: t0.elapsed().as_secs_f64() })
}

fn summary_json(site: &Site, o: &Outcome, transport: &str) -> serde_json::Value {
    let mut lat = o.log.stats.latencies_us.clone();
    lat.sort_by(f64::total_cmp);
    let m = &site.mission;
    let requested =
        o.log.final_states.iter().filter(|(_, s)| *s == covrank_host_example::contract::ObsState::Requested).count();
    serde_json::json!({
        "site": site.name,
        "transport": transport,
        "candidates": site.candidates.len(),
        "executed": o.log.executed.len(),
        "executed_ids": o.log.executed,
        "final_requested": requested,
        "coverage_true_terrain": o.true_score,
        "coverage_engine_view": o.log.executed_score,
        "coverage_unit": COVERAGE_UNIT,
        "cell_size_m": site.a_priori.geometry().cell_size,
        "distance_m": o.log.distance_m,
        "mission_time_used_s": o.log.end_time_s,
        "mission_duration_s": m.duration_s,
        "battery_wh": m.battery_wh,
        "battery_min_wh": o.log.min_energy_wh,
        "battery_reserve_wh": m.reserve_wh(),
        "data_mbit": o.log.data_mbit,
        "data_capacity_mbit": m.data_capacity_mbit,
        "terrain_patches": o.log.terrain_patches,
        "solar_scale_learnt": o.log.solar_scale,
        "planner": o.log.stats,
        "latency_us": {
            "count": lat.len(),
            "p50": percentile(&lat, 0.5),
            "p99": percentile(&lat, 0.99),
            "max": lat.last().copied().unwrap_or(0.0),
        },
        "final_states": o.log.final_states.iter().map(|(i, s)| serde_json::json!({"id": i, "state": s.name()})).collect::<Vec<_>>(),
        "history": o.log.history.iter().map(|(i, s)| serde_json::json!({"id": i, "state": s.map(|s| s.name())})).collect::<Vec<_>>(),
        "samples": o.log.samples,
        "activities": o.log.activities,
        "wall_s": o.wall_s,
    })
}

/// What a coverage score counts (the engine's score(E), `engine::coverage`).
const COVERAGE_UNIT: &str = "cell-weights: the sum over the working-grid cells of the best quality x field of view x \
     visibility x priority among the executed observations (each factor in [0, 1]; a cell seen at full quality \
     with priority 1 counts 1); times the cell area, quality- and priority-weighted square metres";

fn summary_text(v: &serde_json::Value) -> String {
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let p = &v["planner"];
    let l = &v["latency_us"];
    format!(
        "covrank demo: {site} over {transport}\n\
         observations executed: {ex} of {cand} candidates\n\
         coverage score (true terrain): {cov:.1} cell-weights ({cov_m2:.1} weighted m^2 at {cell} m cells; \
         ranker's view with learnt terrain: {view:.1})\n\
         score unit: {unit}\n\
         distance driven: {dist:.1} m\n\
         mission time used: {tu:.0} of {td:.0} s\n\
         battery: lowest {bmin:.1} Wh (reserve {res:.1}, capacity {cap:.0})\n\
         data: {data:.0} of {dcap:.0} Mbit\n\
         events sent: {ev}; answers: {ok} ok, {rf} refused; terrain patches {tp}\n\
         planner: {cy} cycles, {sch} scheduled, {shed} shed, {resc} rescinded, {ch} charges, {tr} traverse repairs\n\
         event->ranking latency: p50 {p50:.1} us, p99 {p99:.1} us ({n} events)\n\
         wall time: {wall:.2} s\n",
        site = v["site"].as_str().unwrap_or("?"),
        transport = v["transport"].as_str().unwrap_or("?"),
        ex = v["executed"],
        cand = v["candidates"],
        cov = f("coverage_true_terrain"),
        view = f("coverage_engine_view"),
        cov_m2 = f("coverage_true_terrain") * f("cell_size_m") * f("cell_size_m"),
        cell = f("cell_size_m"),
        unit = COVERAGE_UNIT,
        dist = f("distance_m"),
        tu = f("mission_time_used_s"),
        td = f("mission_duration_s"),
        bmin = f("battery_min_wh"),
        res = f("battery_reserve_wh"),
        cap = f("battery_wh"),
        data = f("data_mbit"),
        dcap = f("data_capacity_mbit"),
        ev = p["events_sent"],
        rf = p["events_refused"],
        ok = p["events_sent"].as_u64().unwrap_or(0) - p["events_refused"].as_u64().unwrap_or(0),
        tp = v["terrain_patches"],
        cy = p["cycles"],
        sch = p["scheduled"],
        shed = p["shed"],
        resc = p["rescinded"],
        ch = p["charges_added"],
        tr = p["traverse_repairs"],
        p50 = l["p50"].as_f64().unwrap_or(0.0),
        p99 = l["p99"].as_f64().unwrap_or(0.0),
        n = l["count"],
        wall = f("wall_s"),
    )
}

fn write_pictures(site: &Site, log: &MissionLog, out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let mut w = |name: &str, f: &dyn Fn(&Path) -> Result<(), covrank_host_example::raster::RasterError>| {
        let p = out.join(name);
        f(&p).with_context(|| format!("writing {}", p.display()))?;
        written.push(p);
        anyhow::Ok(())
    };
    w("terrain.png", &|p| pictures::terrain_figure(site, p))?;
    w("priority.png", &|p| pictures::priority_figure(site, p))?;
    if let Some(mid) = &log.mid {
        let upto: Vec<_> = log.path.iter().take(log.path.len()).copied().collect();
        // the path driven until the snapshot
        let driven: Vec<_> = upto.into_iter().take(path_index_at(log, mid.time_s)).collect();
        w("coverage_mid.png", &|p| pictures::coverage_figure(site, mid, &driven, p))?;
    }
    w("coverage_final.png", &|p| pictures::final_figure(site, log, p))?;
    w("timeline.png", &|p| pictures::timeline_figure(site, log, p))?;
    Ok(written)
}

/// How many path points the rover had when mission time reached `t` (path points are recorded
/// with the energy log while driving, so count the drive samples up to t).
fn path_index_at(log: &MissionLog, t: f64) -> usize {
    let mut n = 1;
    for a in &log.activities {
        if a.end_s > t + 1e-6 {
            break;
        }
        if a.kind == "traverse" {
            n += ((a.end_s - a.start_s) / covrank_host_example::plan::ENERGY_STEP_S).ceil().max(1.0) as usize;
        }
    }
    n.min(log.path.len())
}

fn timeline_csv(log: &MissionLog) -> String {
    let mut s = String::from("start_s,end_s,kind,id,outcome\n");
    for a in &log.activities {
        s.push_str(&format!(
            "{:.1},{:.1},{},{},{:?}\n",
            a.start_s,
            a.end_s,
            a.kind,
            a.id.map_or(String::new(), |i| i.to_string()),
            a.outcome
        ));
    }
    s
}

/// Runs `covrank demo`.
pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let size = if args.quick { SiteSize::Quick } else { SiteSize::Full };
    let pick = match args.pick {
        PickArg::PerTime => PickRule::PerTime,
        PickArg::Top => PickRule::Top,
        PickArg::Probabilistic => PickRule::Probabilistic,
        PickArg::Paper => PickRule::Paper,
    };
    // the site first: a bad scenario leaves no output folder behind (its errors name the file)
    let site = match &args.scenario {
        Some(p) => Site::from_scenario(p)?,
        None => builtin(args.seed, size),
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let service_scenario = site.write_service_scenario(&args.out.join("site"))?;
    let service_scenario = service_scenario.canonicalize().unwrap_or(service_scenario);
    let shed_mode = if args.removal_loss { ShedMode::RemovalLoss } else { ShedMode::Contribution };
    let knobs = Knobs { pick, shed_mode };
    let service_mode = !args.in_process && shed_mode == ShedMode::Contribution;
    if !args.in_process && !service_mode {
        tracing::warn!("`covrank serve` ranks by the paper's c(o, E); --removal-loss runs in-process");
    }
    let mut prefix = None;
    let (o, transport) = if service_mode {
        let child = ServiceChild::start(&service_scenario, args.seed, TOP_K)?;
        let ranker = IpcRanker::connect(&child.prefix, *site.a_priori.geometry(), SERVICE_TIMEOUT)
            .context("connecting to the `covrank serve` child")?;
        let o = run_with(Box::new(ranker), &site, Strategy::Coverage, knobs, args.seed)?;
        prefix = Some(child.prefix.clone());
        child.stop()?;
        (o, "iceoryx2 (covrank serve child process)")
    } else {
        (run_one(&site, Strategy::Coverage, knobs, args.seed)?, "in-process")
    };
    let pics = write_pictures(&site, &o.log, &args.out)?;
    let mut v = summary_json(&site, &o, transport);
    v["service_prefix"] = serde_json::json!(prefix);
    std::fs::write(args.out.join("summary.json"), serde_json::to_string_pretty(&v)?)?;
    let text = summary_text(&v);
    std::fs::write(args.out.join("summary.txt"), &text)?;
    std::fs::write(args.out.join("timeline.csv"), timeline_csv(&o.log))?;
    let mut out = std::io::stdout().lock();
    write!(out, "{text}")?;
    writeln!(out, "pictures:")?;
    for p in &pics {
        writeln!(out, "  {}", p.display())?;
    }
    writeln!(out, "service scenario (for `covrank serve`): {}", service_scenario.display())?;
    if args.compare {
        let fixed = args.scenario.as_ref().map(|_| site.clone());
        let table = compare(fixed.as_ref(), size, knobs, args.seeds)?;
        std::fs::write(args.out.join("compare.txt"), &table)?;
        write!(out, "{table}")?;
    }
    writeln!(out, "summary: {}", args.out.join("summary.txt").display())?;
    writeln!(out, "done in {:.2} s", t0.elapsed().as_secs_f64())?;
    Ok(())
}

/// Every strategy on seeds 1..=n (the built-in site of each seed, or `fixed` with the seed
/// varying the surprises and the picks); returns the table.
fn compare(fixed: Option<&Site>, size: SiteSize, knobs: Knobs, n: u64) -> anyhow::Result<String> {
    let mut rows = Vec::new();
    for strategy in Strategy::ALL {
        let mut cov = Vec::new();
        let (mut ex, mut dist) = (0.0, 0.0);
        for seed in 1..=n {
            let site = fixed.cloned().unwrap_or_else(|| builtin(seed, size));
            let o = run_one(&site, strategy, knobs, seed)?;
            cov.push(o.true_score);
            ex += o.log.executed.len() as f64;
            dist += o.log.distance_m;
        }
        rows.push((strategy, cov, ex / n as f64, dist / n as f64));
    }
    let coverage = rows[0].1.clone();
    let what = fixed.map_or(format!("built-in {size:?} site of each seed"), |s| format!("site {}", s.name));
    let mut s = format!(
        "comparison over {n} seeds ({what}; same resources and surprises per seed)\n\
         strategy   mean coverage   min     max     executed  distance m  coverage wins on seeds\n"
    );
    for (strategy, cov, ex, dist) in &rows {
        let mean = cov.iter().sum::<f64>() / cov.len() as f64;
        let lo = cov.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = cov.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let wins = coverage.iter().zip(cov).filter(|(c, b)| *c > *b).count();
        let wins = if *strategy == Strategy::Coverage { "-".to_string() } else { format!("{wins}/{n}") };
        s.push_str(&format!(
            "{:<10} {:>13.1} {:>7.1} {:>7.1} {:>9.1} {:>11.1}  {}\n",
            strategy.name(),
            mean,
            lo,
            hi,
            ex,
            dist,
            wins
        ));
    }
    Ok(s)
}
