//! `covrank experiment fig11`'s arguments, checked into a [`Plan`] (what one run measures), and
//! the site: one fine synthetic terrain downsampled by every factor k of the plan.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use covrank_component::engine::instrument::Instrument;
use covrank_component::engine::terrain::downsample;
use covrank_component::engine::terrain::synthetic::SyntheticSite;
use covrank_component::engine::{Grid, Threads, Workers};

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
    /// threads of the site's generation and of the problem sets' engine builds (their
    /// overlays): 0 every core, 1 serial; the single-overlay timings of (a) run on one
    #[arg(long, default_value_t = 0)]
    pub threads: u16,
}

/// Finest cell size, metres (the paper's 0.1 m per pixel).
pub(super) const FINE_CELL: f64 = 0.1;

/// What one run measures.
#[derive(Debug, Clone)]
pub(super) struct Plan {
    /// side of the square site, fine cells
    pub(super) side_cells: usize,
    /// downsampling factors, the first 1
    pub(super) ks: Vec<usize>,
    pub(super) sets: usize,
    pub(super) observations: usize,
    pub(super) planned: usize,
    pub(super) seed: u64,
    /// wall time spent on one timing point
    pub(super) budget: Duration,
    /// at least this many samples per timing point
    pub(super) min_samples: usize,
    /// observer positions per timing point of (a)
    pub(super) positions: usize,
    /// where the site is generated and the problem sets' overlays are computed
    pub(super) workers: Workers,
}

impl Plan {
    pub(super) fn new(a: &Fig11Args) -> anyhow::Result<Self> {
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
        let workers = Workers::new(Threads::count(a.threads.into()));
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
                workers,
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
                workers,
            }
        })
    }

    pub(super) fn side_m(&self) -> f64 {
        self.side_cells as f64 * FINE_CELL
    }
}

/// The working terrain of every k, and the instruments.
pub(super) struct Site {
    /// (k, working terrain) in the plan's order
    pub(super) grids: Vec<(usize, Grid<f32>)>,
    /// the site spec, for the record
    pub(super) spec: String,
}

pub(super) fn site(plan: &Plan) -> anyhow::Result<Site> {
    let spec = format!("synthetic:craters?seed={}&size={}&cell={FINE_CELL}", plan.seed, plan.side_cells);
    let fine = SyntheticSite::parse(&spec).context("the experiment's site")?.generate_on(&plan.workers);
    let mut grids = Vec::new();
    for &k in &plan.ks {
        grids.push((k, downsample(&fine, k).with_context(|| format!("downsampling by {k}"))?));
    }
    Ok(Site { grids, spec })
}

pub(super) fn cell_m(k: usize) -> f64 {
    FINE_CELL * k as f64
}

/// The instruments of the problem sets (the engine's presets, minus the 0.8 m contact
/// instrument, which no grid coarser than 0.4 m can represent).
pub(super) fn instruments() -> Vec<Instrument> {
    vec![
        Instrument::navcam(),
        Instrument::navcam_frame(),
        Instrument::pancam(),
        Instrument::mini_tes(),
        Instrument::hazcam(),
    ]
}
