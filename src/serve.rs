//! `covrank serve --scenario S --prefix P [--mode spin|spin-sleep|sleep] [--top-k 32]
//! [--max-monitors 2] [--window-cells 65536] [--keyframe-ms 1000] [--threads N]`: builds the engine from a
//! scenario and serves it over iceoryx2 until SIGINT/SIGTERM.

use std::path::PathBuf;

use anyhow::Context;
use covrank_component::engine::{EngineConfig, Scenario, Threads};
use covrank_component::service::{CoverageService, Mode, ServiceConfig};

/// Arguments of `covrank serve`.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// the scenario file (.toml or .json)
    #[arg(long)]
    pub scenario: PathBuf,
    /// instance prefix: service names `covrank/<prefix>/...`, /dev/shm files `covrank_<prefix>_*`
    #[arg(long, default_value = "default")]
    pub prefix: String,
    /// how the event loop waits: sleep on a WaitSet (default), spin (a core), or spin then sleep
    #[arg(long, value_enum, default_value_t = ModeArg::Sleep)]
    pub mode: ModeArg,
    /// K: requested and pending entries per ranking (and the k of the upper bound), at least 1
    #[arg(long, default_value_t = 32, value_parser = crate::at_least_one::<usize>)]
    pub top_k: usize,
    /// seed of the probabilistic add/shed suggestions
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// do not notify the host after publishing (for hosts that spin)
    #[arg(long)]
    pub no_notify: bool,
    /// read-only monitors the instance takes besides the controlling host
    #[arg(long, default_value_t = covrank_ipc_types::DEFAULT_MAX_MONITORS)]
    pub max_monitors: usize,
    /// largest changed coverage window sent as a window (cells); larger changes go as full grids
    #[arg(long, default_value_t = covrank_ipc_types::DEFAULT_WINDOW_CELLS)]
    pub window_cells: usize,
    /// publish a changed coverage matrix in full at least this often, milliseconds (0: never)
    #[arg(long, default_value_t = 1000)]
    pub keyframe_ms: u64,
    /// threads of the engine's bulk work (its build, terrain patches): 0 every core, 1 serial
    #[arg(long, default_value_t = 0)]
    pub threads: u16,
}

/// `--mode`
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ModeArg {
    /// busy-poll (benchmarks)
    Spin,
    /// busy-poll for 1 ms after the last message, then sleep
    SpinSleep,
    /// sleep on the WaitSet
    Sleep,
}

/// Runs the service until a termination signal.
pub fn run(args: &ServeArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?; // its errors name the file
    let engine = scenario
        .build_with(&EngineConfig { seed: args.seed, ..EngineConfig::default() }, Threads::count(args.threads.into()))
        .with_context(|| format!("building the engine from {}", args.scenario.display()))?;
    let mut config = ServiceConfig::new(&args.prefix);
    config.mode = match args.mode {
        ModeArg::Spin => Mode::Spin,
        ModeArg::SpinSleep => Mode::SpinSleep,
        ModeArg::Sleep => Mode::Sleep,
    };
    config.top_k = args.top_k;
    config.notify_host = !args.no_notify;
    config.max_monitors = args.max_monitors;
    config.window_cells = args.window_cells;
    config.keyframe_interval = std::time::Duration::from_millis(args.keyframe_ms);
    let service = CoverageService::new(engine, config).context("starting the service")?;
    tracing::info!(prefix = %args.prefix, epoch = service.epoch(), "serving");
    let stop = service.run(|| false).context("service loop")?;
    tracing::info!(?stop, "service stopped");
    Ok(())
}
