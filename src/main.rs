//! The command line: `version | demo | rank | serve | viewshed | experiment`.
//!
//! Every command logs through `tracing` to stderr: warnings and errors by default (`serve`: also
//! info), `-v` / `-vv` / `-vvv` for info / debug / trace, `-q` for errors only, `-qq` for
//! nothing; `RUST_LOG`, when set, replaces that level with its own filter.
//!
//! Exit codes: 0 on success (also when stdout is closed early, as by `covrank rank ... | head`), 1
//! on any error: bad arguments, bad input files, or a failure. An error is printed as one
//! `error: ...` message on stderr: the context and its causes on one line, each cause once, never
//! a backtrace.
#![forbid(unsafe_code)]

use std::process::ExitCode;
use std::sync::OnceLock;

use clap::{ArgAction, Parser, Subcommand};

mod demo;
mod experiment;
mod rank;
mod serve;
mod viewshed;
mod watch;

#[derive(Debug, Parser)]
#[command(name = "covrank", version, about = "Spatial-coverage ranking for planetary rovers")]
struct Cli {
    /// more log output on stderr (-v info, -vv debug, -vvv trace); RUST_LOG, when set, replaces it
    #[arg(short, long, action = ArgAction::Count, global = true)]
    verbose: u8,
    /// less log output on stderr (-q errors only, -qq nothing)
    #[arg(short, long, action = ArgAction::Count, global = true, conflicts_with = "verbose")]
    quiet: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print the versions of covrank and of its wire contract on stdout.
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

/// Log levels by number: what `-v` and `-q` step through.
const LEVELS: [&str; 6] = ["off", "error", "warn", "info", "debug", "trace"];
/// The default level of the one-shot commands (warn) and of `serve` (info).
const BASE_LEVEL: u8 = 2;
/// The default level of `serve`.
pub(crate) const SERVE_LEVEL: u8 = 3;

static LOG_LEVEL: OnceLock<u8> = OnceLock::new();

/// The log level in use (an index of [`LEVELS`]); a child `covrank serve` is given the same.
pub(crate) fn log_level() -> u8 {
    LOG_LEVEL.get().copied().unwrap_or(BASE_LEVEL)
}

/// The `-v` / `-q` flags that give a `covrank serve` child the log level in use.
pub(crate) fn serve_log_flags() -> Vec<&'static str> {
    let level = log_level();
    if level >= SERVE_LEVEL {
        vec!["-v"; usize::from(level - SERVE_LEVEL)]
    } else {
        vec!["-q"; usize::from(SERVE_LEVEL - level)]
    }
}

/// A clap value parser for counts that must be at least 1.
pub(crate) fn at_least_one<T>(s: &str) -> Result<T, String>
where
    T: std::str::FromStr + Default + PartialEq,
    T::Err: std::fmt::Display,
{
    match s.parse::<T>() {
        Ok(n) if n == T::default() => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("{e} (give a whole number >= 1)")),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // --help and --version print on stdout and succeed; every usage error is an error
            let code = if e.use_stderr() { ExitCode::FAILURE } else { ExitCode::SUCCESS };
            let _ = e.print();
            return code;
        }
    };
    let base = if matches!(cli.command, Command::Serve(_)) { SERVE_LEVEL } else { BASE_LEVEL };
    let level = (i16::from(base) + i16::from(cli.verbose) - i16::from(cli.quiet)).clamp(0, 5) as u8;
    let _ = LOG_LEVEL.set(level);
    if let Err(message) = init_tracing(level, matches!(cli.command, Command::Serve(_))) {
        eprintln!("error: {message}");
        return ExitCode::FAILURE;
    }
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Version => {
            use std::io::Write;
            let mut out = std::io::stdout().lock();
            writeln!(out, "covrank {}", env!("CARGO_PKG_VERSION"))?;
            writeln!(out, "wire contract {}", covrank_ipc_types::WIRE_VERSION)?;
            Ok(())
        }
        Command::Demo(args) => demo::run(args),
        Command::Rank(args) => rank::run(&args),
        Command::Serve(args) => serve::run(&args),
        Command::Viewshed(args) => viewshed::run(&args),
        Command::Experiment(args) => experiment::run(&args),
        Command::Watch(args) => watch::run(&args),
    }
}

/// The error and its causes on one line, `: `-separated; a cause whose text the line already
/// holds (an error that prints its source in its own message) is left out.
fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

/// Did the error come from writing to a closed stdout (a reader such as `head` that stopped)?
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            || c.downcast_ref::<serde_json::Error>()
                .is_some_and(|j| j.io_error_kind() == Some(std::io::ErrorKind::BrokenPipe))
    })
}

/// Logs to stderr at `LEVELS[level]`, or by RUST_LOG when it is set; iceoryx2 logs through the
/// same `tracing` backend. The service's lines carry timestamps, the one-shot commands' do not.
fn init_tracing(level: u8, timestamps: bool) -> Result<(), String> {
    use std::io::IsTerminal;
    let filter = match std::env::var("RUST_LOG") {
        Ok(v) if !v.trim().is_empty() => tracing_subscriber::EnvFilter::try_new(&v)
            .map_err(|e| format!("RUST_LOG={v:?} is not a valid log filter: {e}"))?,
        _ => tracing_subscriber::EnvFilter::new(LEVELS[usize::from(level)]),
    };
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    // a subscriber already set (never, in this binary) is not an error
    let _ = if timestamps { builder.try_init() } else { builder.without_time().try_init() };
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cause_already_in_the_message_is_printed_once() {
        /// An error that prints its source in its own message, as thiserror's `{source}` does.
        #[derive(Debug)]
        struct Read(std::io::Error);
        impl std::fmt::Display for Read {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "cannot read x.toml: {}", self.0)
            }
        }
        impl std::error::Error for Read {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.0)
            }
        }
        let io = std::io::Error::other("no such file");
        let e = anyhow::Error::new(Read(io)).context("building x.toml");
        assert_eq!(one_line(&e), "building x.toml: cannot read x.toml: no such file");
    }

    #[test]
    fn counts_of_zero_are_refused() {
        assert_eq!(at_least_one::<usize>("3"), Ok(3));
        assert!(at_least_one::<usize>("0").is_err());
        assert!(at_least_one::<u64>("-1").is_err());
    }

    #[test]
    fn broken_pipes_are_recognised_through_context() {
        let e = anyhow::Error::new(std::io::Error::from(std::io::ErrorKind::BrokenPipe)).context("writing");
        assert!(is_broken_pipe(&e));
        assert!(!is_broken_pipe(&anyhow::anyhow!("other")));
    }
}
