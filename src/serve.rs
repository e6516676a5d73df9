//! `covrank serve --scenario S --prefix P [--mode spin|spin-sleep|sleep] [--top-k 32]
//! [--max-monitors 2] [--window-cells 65536] [--keyframe-ms 1000] [--spin-window-us 1000]
//! [--threads N] [--state-dir DIR [--fsync os|message] [--snapshot-every N] [--keep-journal]]
//! [--max-observations N] [--max-state-mb MB]`: builds the engine from a scenario and serves it
//! over iceoryx2 until SIGINT/SIGTERM; with a state directory it first restores what a previous
//! run applied.

use std::path::PathBuf;

use anyhow::Context;
use covrank_component::engine::{EngineConfig, Scenario, Threads};
use covrank_component::service::journal::SyncPolicy;
use covrank_component::service::{CoverageService, Mode, ServiceConfig, StateConfig, limits};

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
    /// spin-sleep mode: how long the loop busy-polls after the last message before it sleeps,
    /// microseconds
    #[arg(long, default_value_t = 1000)]
    pub spin_window_us: u64,
    /// threads of the engine's bulk work (its build, terrain patches): 0 every core, 1 serial
    #[arg(long, default_value_t = 0)]
    pub threads: u16,
    /// keep a journal and snapshots here and restore them on start: a restart loses no applied
    /// message (without it, a restart starts again from the scenario)
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    /// when the journal reaches the device: `os` (written before each answer, flushed by the
    /// kernel: survives a killed service, not a power loss) or `message` (fdatasync before each
    /// answer: survives a power loss, costs a disk flush per message)
    #[arg(long, value_enum, default_value_t = FsyncArg::Os, requires = "state_dir")]
    pub fsync: FsyncArg,
    /// snapshot (and rebuild the engine canonically) every N applied events, at least 1
    #[arg(long, default_value_t = 4096, value_parser = crate::at_least_one::<u64>, requires = "state_dir")]
    pub snapshot_every: u64,
    /// keep every journal segment and snapshot (an audit trail) instead of the last two
    #[arg(long, requires = "state_dir")]
    pub keep_journal: bool,
    /// refuse an add (ERR_CAPACITY) when this many observations are live
    #[arg(long, default_value_t = covrank_component::service::limits::DEFAULT_MAX_OBSERVATIONS, value_parser = crate::at_least_one::<usize>)]
    pub max_observations: usize,
    /// refuse an add (ERR_CAPACITY) that would take the live observations' estimated engine
    /// memory above this many MiB (the estimate of the service's `limits` module)
    #[arg(long, default_value_t = 1024, value_parser = crate::at_least_one::<usize>)]
    pub max_state_mb: usize,
}

/// `--fsync`
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum FsyncArg {
    /// fdatasync after every journal record, before the answer
    Message,
    /// write per record; the kernel flushes
    Os,
}

/// `--mode`
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ModeArg {
    /// busy-poll (benchmarks)
    Spin,
    /// busy-poll for the spin window (`--spin-window-us`) after the last message, then sleep
    SpinSleep,
    /// sleep on the WaitSet
    Sleep,
}

/// Runs the service until a termination signal.
pub fn run(args: &ServeArgs) -> anyhow::Result<()> {
    limits::check_top_k(args.top_k, args.window_cells, args.max_monitors).map_err(anyhow::Error::msg)?;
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
    config.spin_window = std::time::Duration::from_micros(args.spin_window_us);
    config.max_observations = args.max_observations;
    config.max_state_bytes = args.max_state_mb.saturating_mul(1 << 20);
    config.state = args.state_dir.as_ref().map(|dir| StateConfig {
        sync: match args.fsync {
            FsyncArg::Message => SyncPolicy::PerMessage,
            FsyncArg::Os => SyncPolicy::Os,
        },
        snapshot_every: args.snapshot_every,
        keep_all: args.keep_journal,
        ..StateConfig::new(dir)
    });
    let service = CoverageService::open(engine, config).context("starting the service")?;
    let r = service.restored();
    if args.state_dir.is_some() {
        tracing::info!(
            snapshot_records = r.snapshot_records,
            replayed = r.replayed,
            last_sequence = r.last_sequence,
            restart_ms = (r.load + r.replay).as_secs_f64() * 1e3,
            "state restored"
        );
    }
    tracing::info!(prefix = %args.prefix, epoch = service.epoch(), "serving");
    let stop = service.run(|| false).context("service loop")?;
    tracing::info!(?stop, "service stopped");
    Ok(())
}
