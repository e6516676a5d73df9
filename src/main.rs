//! The covrank command line: `serve | demo | viewshed | rank | experiment`.

use clap::{Parser, Subcommand};

mod demo;
mod experiment;
mod rank;
mod serve;
mod viewshed;
mod watch;

#[derive(Debug, Parser)]
#[command(name = "covrank", version, about = "Spatial-coverage ranking for planetary rovers")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print the version of the wire contract and exit.
    Version,
    /// Run the example host (CASPER-like planner + simulated rover) on the built-in site and
    /// write pictures, a timeline and a summary.
    Demo(demo::DemoArgs),
    /// Print scores, both rankings and the upper bound of a scenario.
    Rank(rank::RankArgs),
    /// Serve a scenario's engine over iceoryx2 shared memory until SIGINT/SIGTERM.
    Serve(serve::ServeArgs),
    /// Write the visibility of every DEM cell from one observer (1 visible, 0 not, 2 beyond range).
    Viewshed(viewshed::ViewshedArgs),
    /// Reproduce a figure of the paper on covrank's engine (`experiment fig11`).
    Experiment(experiment::ExperimentArgs),
    /// Monitor a running service: the descriptor, then each ranking and coverage version.
    Watch(watch::WatchArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Version => {
            eprintln!("covrank {}", env!("CARGO_PKG_VERSION"));
            Ok(())
        }
        Command::Demo(args) => demo::run(args),
        Command::Rank(args) => rank::run(&args),
        Command::Serve(args) => {
            init_tracing();
            serve::run(&args)
        }
        Command::Viewshed(args) => viewshed::run(&args),
        Command::Experiment(args) => experiment::run(&args),
        Command::Watch(args) => watch::run(&args),
    }
}

/// Logs to stderr, filtered by RUST_LOG (default `info`); iceoryx2 logs through the same
/// `tracing` backend.
fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    use std::io::IsTerminal;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
}
