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
//!   time to build the whole engine for the set from scratch (overlays included, computed on
//!   `--threads` threads, every core by default);
//! * **(c)** the ranking quality: N random problem sets, each of `planned` observations already
//!   in the plan (they make P) and M requested ones of random instruments (Navcam panorama and
//!   frame, Pancam, Mini-TES, Hazcam), positions and azimuths. Each set is ranked at every k; the
//!   contributions are correlated with those at the finest k (Spearman's rho, Kendall's tau-b)
//!   and the top picks compared; means over the sets.
//!
//! Files in the output directory: `fig11a.csv`, `fig11b.csv`, `fig11c.csv`, `fig11c_sets.csv`
//! (one row per set and k) and `fig11a.svg`, `fig11b.svg`, `fig11c.svg`. The problem sets and
//! everything in `fig11c*.csv` are deterministic given `--seed`; the times are measurements.
//!
//! Modules: `plan` (the arguments checked into a plan, the site), `timing` ((a) and the timing
//! loop), `problems` ((b) and (c): the problem sets and their rankings) and `report` (the
//! aggregates, CSV and SVG files and the summary).

mod plan;
mod problems;
mod report;
mod stats;
mod svg;
mod timing;

use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};

pub use plan::Fig11Args;
use plan::{Plan, site};
use problems::{SetResult, problem_sets, run_set};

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

/// Runs `covrank experiment`.
pub fn run(args: &ExperimentArgs) -> anyhow::Result<()> {
    match &args.which {
        Which::Fig11(a) => fig11(a),
    }
}

fn bar(len: u64, what: &str) -> ProgressBar {
    let b = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template("{msg:>28} [{bar:32}] {pos}/{len} {elapsed_precise}") {
        b.set_style(style.progress_chars("=> "));
    }
    b.set_message(what.to_string());
    b
}

fn fig11(a: &Fig11Args) -> anyhow::Result<()> {
    let plan = Plan::new(a)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let started = Instant::now();
    let site = site(&plan)?;
    tracing::info!(site = %site.spec, "site generated");

    let b = bar((site.grids.len() * 2) as u64, "(a) overlay, contribution");
    let rows_a = timing::fig11a(&plan, &site, &b);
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

    let (rows_bc, sets_csv) = report::aggregate(&site, &results);
    report::write_csvs(&a.out, &plan, &rows_a, &rows_bc, &sets_csv)?;
    report::write_charts(&a.out, &plan, &rows_a, &rows_bc)?;
    report::print_summary(&a.out, &plan, &site, &rows_a, &rows_bc, started)
}
