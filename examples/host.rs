//! A Rust host of a running covrank service, in one short file: connect, read the descriptor,
//! upload a terrain, add an observation by instrument name, schedule the best, read the ranking
//! and the coverage, and handle an error answer.
//!
//! ```text
//! covrank serve --scenario examples/scenarios/small.toml --prefix demo &
//! cargo run --example host -- demo
//! ```
#![allow(clippy::print_stdout)]

use std::time::Duration;

use covrank_component::client::{Client, ClientConfig, ClientError, Observation};
use covrank_ipc_types::{ErrorCode, GridKind, GridScope};

/// Runs the host against the service of `prefix`; returns the ids it scheduled.
pub fn run(prefix: &str) -> Result<Vec<u32>, ClientError> {
    let t = Duration::from_secs(10);
    let mut host = Client::connect(ClientConfig::new(prefix))?;
    let d = *host.descriptor();
    println!(
        "covrank {} (wire v{}): {} x {} cells of {} m",
        d.crate_version_str(),
        d.wire_version,
        d.rows,
        d.cols,
        d.cell_size
    );
    for i in d.instruments() {
        println!("  instrument {} = {:?}, mast {} m, fov {} deg", i.index, i.name_str(), i.mast_height, i.fov_deg);
    }
    // a terrain: a gentle slope down to the east, written straight into shared memory
    let cols = d.cols as usize;
    let full = host.full_window();
    host.apply(|h| h.send_grid_with(GridKind::Terrain, GridScope::Full, full, |i| -0.05 * (i % cols) as f32), t)?;
    // an observation by instrument name, in the middle of the site
    let navcam = host.instrument("navcam")?;
    let (x, y) =
        (d.origin_x + 0.5 * f64::from(d.cols) * d.cell_size, d.origin_y - 0.5 * f64::from(d.rows) * d.cell_size);
    let obs = Observation { id: 900, instrument: navcam, x, y, azimuth_deg: 0.0, cost: 1.0 };
    let ranking = host.apply(|h| h.add(&obs), t)?;
    // schedule the best requested observation
    let best = ranking.requested.first().map(|e| e.id).ok_or(ClientError::Timeout(t, "a requested observation"))?;
    let ranking = host.apply(|h| h.schedule(best), t)?;
    println!(
        "scheduled {best}: score(P) = {:.3}, bound {:.3}",
        ranking.header.pending_score, ranking.header.upper_bound
    );
    for e in ranking.requested.iter().take(3) {
        println!("  next: {} contributes {:.3}", e.id, e.contribution);
    }
    host.wait_coverage(&ranking.header, t)?;
    if let Some(p) = host.pending_coverage()? {
        let covered = p.values().iter().filter(|v| **v > 0.0).count();
        println!("P version {}: {covered} cells covered", p.header().version);
    }
    // an error answer: scheduling an id the service does not know
    match host.apply(|h| h.schedule(424_242), t) {
        Err(ClientError::Refused { code: ErrorCode::UnknownId, field, .. }) => {
            println!("refused as expected ({field})")
        }
        other => println!("unexpected: {other:?}"),
    }
    Ok(vec![best])
}

#[allow(dead_code)]
fn main() -> Result<(), ClientError> {
    let prefix = std::env::args().nth(1).unwrap_or_else(|| "default".to_owned());
    run(&prefix).map(|_| ())
}
