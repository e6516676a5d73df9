//! `covrank rank --scenario S [--json] [--k K] [--shed-mode M] [--rank-by R] [--threads N]`: builds the engine
//! from a scenario and prints the scores, both rankings (each headed by what orders it) and the
//! upper bound.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use covrank_component::engine::{CoverageEngine, EngineConfig, RankBy, Scenario, ShedMode, Threads};
use serde::Serialize;

/// Arguments of `covrank rank`.
#[derive(Debug, clap::Args)]
pub struct RankArgs {
    /// the scenario file (.toml or .json)
    #[arg(long)]
    pub scenario: PathBuf,
    /// print JSON instead of text
    #[arg(long)]
    pub json: bool,
    /// k of the upper bound: the best score reachable by adding k more observations (at least 1)
    #[arg(long, default_value_t = 1, value_parser = crate::at_least_one::<usize>)]
    pub k: usize,
    /// what ranks the pending observations: contribution (c(o, E), the paper) or removal-loss
    /// (score(P) - score(P without o))
    #[arg(long, value_enum, default_value_t = ShedArg::Contribution)]
    pub shed_mode: ShedArg,
    /// whether both rankings divide by the observations' cost: contribution or per-unit-cost
    #[arg(long, value_enum, default_value_t = RankByArg::Contribution)]
    pub rank_by: RankByArg,
    /// threads of the engine's bulk work (its build, terrain patches): 0 every core, 1 serial
    #[arg(long, default_value_t = 0)]
    pub threads: u16,
}

/// `--shed-mode`
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ShedArg {
    /// c(o, E)
    Contribution,
    /// score(P) - score(P without o)
    RemovalLoss,
}

/// `--rank-by`
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum RankByArg {
    /// the contribution
    Contribution,
    /// contribution / cost
    PerUnitCost,
}

#[derive(Debug, Serialize)]
struct Entry {
    id: u32,
    contribution: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    executed_score: f64,
    pending_score: f64,
    requested: Vec<Entry>,
    pending: Vec<Entry>,
    upper_bound: f64,
}

fn report(engine: &CoverageEngine, k: usize) -> Report {
    Report {
        executed_score: engine.executed_score(),
        pending_score: engine.pending_score(),
        requested: engine.requested_ranking().map(|e| Entry { id: e.id, contribution: e.contribution }).collect(),
        pending: engine.pending_ranking().map(|e| Entry { id: e.id, contribution: e.contribution }).collect(),
        upper_bound: engine.upper_bound(k),
    }
}

/// The headings of the two lists: what each is ordered by, and what the numbers are (the
/// contribution itself, also when the order divides it by the cost).
fn headings(args: &RankArgs) -> (String, String) {
    let (requested, pending) = match args.shed_mode {
        ShedArg::Contribution => ("c(o, P)", "c(o, E)"),
        ShedArg::RemovalLoss => ("c(o, P)", "removal loss score(P) - score(P without o)"),
    };
    match args.rank_by {
        RankByArg::Contribution => {
            (format!("requested (highest {requested} first):"), format!("pending (lowest {pending} first):"))
        }
        RankByArg::PerUnitCost => (
            format!("requested (highest {requested} / cost first; shown: {requested}):"),
            format!("pending (lowest {pending} / cost first; shown: {pending}):"),
        ),
    }
}

/// Runs `covrank rank`.
pub fn run(args: &RankArgs) -> anyhow::Result<()> {
    // the scenario's errors name its file
    let scenario = Scenario::load(&args.scenario)?;
    let config = EngineConfig {
        shed_mode: match args.shed_mode {
            ShedArg::Contribution => ShedMode::Contribution,
            ShedArg::RemovalLoss => ShedMode::RemovalLoss,
        },
        rank_by: match args.rank_by {
            RankByArg::Contribution => RankBy::Contribution,
            RankByArg::PerUnitCost => RankBy::PerUnitCost,
        },
        seed: 0,
    };
    let engine = scenario
        .build_with(&config, Threads::count(args.threads.into()))
        .with_context(|| format!("building the engine of {}", args.scenario.display()))?;
    let r = report(&engine, args.k);
    let mut out = std::io::stdout().lock();
    if args.json {
        serde_json::to_writer_pretty(&mut out, &r)?;
        writeln!(out)?;
        return Ok(());
    }
    let g = engine.geometry();
    let c = engine.counts();
    writeln!(out, "working grid      {} x {} cells of {} m", g.rows, g.cols, g.cell_size)?;
    writeln!(
        out,
        "observations      {} requested, {} pending, {} committed, {} executed",
        c.requested, c.pending, c.committed, c.executed
    )?;
    writeln!(out, "executed score    {:.4}", r.executed_score)?;
    writeln!(out, "pending score     {:.4}", r.pending_score)?;
    writeln!(out, "upper bound (k={}) {:.4}", args.k, r.upper_bound)?;
    let (requested, pending) = headings(args);
    writeln!(out, "{requested}")?;
    for e in &r.requested {
        writeln!(out, "  {:>8}  {:.4}", e.id, e.contribution)?;
    }
    writeln!(out, "{pending}")?;
    for e in &r.pending {
        writeln!(out, "  {:>8}  {:.4}", e.id, e.contribution)?;
    }
    Ok(())
}
