//! `covrank watch --prefix P [--count N]`: a read-only monitor of a running service. Prints the
//! descriptor, then each ranking (top entries, scores, bound) and the coverage versions as they
//! stream, until Ctrl-C (or N rankings).

use std::io::Write;
use std::time::Duration;

use anyhow::Context;
use covrank_component::client::{Client, ClientConfig};

/// Arguments of `covrank watch`.
#[derive(Debug, clap::Args)]
pub struct WatchArgs {
    /// instance prefix of the service
    #[arg(long, default_value = "default")]
    pub prefix: String,
    /// stop after this many rankings (default: until Ctrl-C)
    #[arg(long)]
    pub count: Option<u64>,
    /// entries of each ranking to print
    #[arg(long, default_value_t = 5)]
    pub top: usize,
    /// how long to wait for the service to appear, seconds
    #[arg(long, default_value_t = 10)]
    pub connect_timeout: u64,
}

/// Watches until Ctrl-C or `--count` rankings.
pub fn run(args: &WatchArgs) -> anyhow::Result<()> {
    let mut config = ClientConfig::monitor(&args.prefix);
    config.handle_signals = true;
    config.connect_timeout = Duration::from_secs(args.connect_timeout);
    let mut client = Client::connect(config).with_context(|| format!("watching prefix {:?}", args.prefix))?;
    let mut out = std::io::stdout().lock();
    let d = *client.descriptor();
    writeln!(
        out,
        "descriptor: covrank {} wire v{} epoch {:#x} controller {:#x}; grid {} x {} cells of {} m at ({}, {}); top-K {}",
        d.crate_version_str(),
        d.wire_version,
        d.epoch,
        d.controller,
        d.rows,
        d.cols,
        d.cell_size,
        d.origin_x,
        d.origin_y,
        d.top_k
    )?;
    for i in d.instruments() {
        let knots: Vec<String> = i.knots().iter().map(|k| format!("({}, {})", k.distance, k.quality)).collect();
        writeln!(
            out,
            "instrument {} {:?}: mast {} m, target {} m, fov {} deg, profile {}",
            i.index,
            i.name_str(),
            i.mast_height,
            i.target_height,
            i.fov_deg,
            knots.join(" ")
        )?;
    }
    out.flush()?;
    let mut last = None;
    let mut seen = 0u64;
    while args.count.is_none_or(|n| seen < n) {
        if client.termination_requested() {
            break;
        }
        let Some(r) = client.next_ranking(last, Duration::from_millis(200))? else { continue };
        last = Some((r.header.epoch, r.header.ranking_number));
        seen += 1;
        let h = &r.header;
        let top: Vec<String> =
            r.requested.iter().take(args.top).map(|e| format!("{}:{:.4}", e.id, e.contribution)).collect();
        let shed: Vec<String> =
            r.pending.iter().take(args.top).map(|e| format!("{}:{:.4}", e.id, e.contribution)).collect();
        writeln!(
            out,
            "ranking {} seq {} host {:#x}: E {:.4} P {:.4} bound {:.4} | requested {} [{}] | pending {} [{}] | coverage E v{} P v{}",
            h.ranking_number,
            h.last_sequence,
            h.host,
            h.executed_score,
            h.pending_score,
            h.upper_bound,
            h.requested,
            top.join(" "),
            h.pending,
            shed.join(" "),
            h.executed_version,
            h.pending_version
        )?;
        out.flush()?;
    }
    Ok(())
}
