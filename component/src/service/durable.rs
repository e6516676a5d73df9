//! A service whose truth survives a restart: with a state directory
//! ([`ServiceConfig::state`](super::ServiceConfig::state)), the service journals every
//! sequenced message of the controlling host and every change of control
//! ([`journal`] records), snapshots its logical state every `snapshot_every` applied
//! events ([`snapshot`] files), and on start loads the newest whole snapshot and
//! replays the journal after it.
//!
//! # The restart protocol
//!
//! A restarted service announces a new epoch (as every start does) with the flags
//! [`DESCRIPTOR_FLAG_DURABLE`](covrank_ipc_types::DESCRIPTOR_FLAG_DURABLE) and, when a host
//! controlled the instance, [`DESCRIPTOR_FLAG_AWAITING_ACK`](covrank_ipc_types::DESCRIPTOR_FLAG_AWAITING_ACK)
//! with that host as the descriptor's `controller`; its first ranking carries the last sequence
//! number applied (`last_sequence`). Until the controller acknowledges the epoch
//! ([`REQUEST_ACK_EPOCH`](covrank_ipc_types::REQUEST_ACK_EPOCH), sequence number 0) every other
//! message of it is refused with
//! [`ERR_EPOCH_UNACKNOWLEDGED`](covrank_ipc_types::ERR_EPOCH_UNACKNOWLEDGED) and changes
//! nothing, and a claim by another host is refused for [`RESTORED_CLAIM_GRACE`] (after that the
//! restored claim lapses, as a dead controller's does). The acknowledgement's answer gives, in
//! `expected_sequence`, the first sequence number the service has not applied; the host then
//! sends its unanswered messages from there under their original numbers
//! (`client::recovery` does this for Rust hosts). A claim by the restored controller itself
//! also ends the wait (the host starts afresh from the claim's number).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::adapter::RankingEngine;
use super::journal::{self, Entry, SyncPolicy, Writer};
use super::snapshot::{self, DurableEngine, EngineState, Snapshot};
use super::{Core, Holder, ServiceError};

/// How long a claim restored from the state directory is held for its host before another
/// host's claim may take the instance.
pub const RESTORED_CLAIM_GRACE: Duration = Duration::from_secs(10);

/// Where and how a durable service keeps its state.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StateConfig {
    /// the state directory (created if missing; one instance per directory)
    pub dir: PathBuf,
    /// when the journal is flushed to the device
    pub sync: SyncPolicy,
    /// a snapshot (and a canonical rebuild) every this many applied events (at least 1)
    pub snapshot_every: u64,
    /// keep every journal segment and snapshot (an audit trail) instead of the last two
    /// generations
    pub keep_all: bool,
}

impl StateConfig {
    /// Defaults: written per message and flushed by the kernel ([`SyncPolicy::Os`]), a snapshot
    /// every 4096 applied events, two generations.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into(), sync: SyncPolicy::Os, snapshot_every: 4096, keep_all: false }
    }
}

/// What a restart found and did (logged, and returned for tests and the CLI).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Restored {
    /// journal records covered by the snapshot loaded (0: none, the scenario)
    pub snapshot_records: u64,
    /// journal records replayed after it
    pub replayed: u64,
    /// bytes of a torn or corrupt tail dropped from the last segment
    pub dropped_bytes: u64,
    /// the last sequence number handled before the restart
    pub last_sequence: u64,
    /// time to load the snapshot and rebuild the engine from it
    pub load: Duration,
    /// time to replay the journal tail
    pub replay: Duration,
}

/// The durable part of a running service.
pub(super) struct Durable<E> {
    config: StateConfig,
    writer: Option<Writer>,
    /// journal records written or replayed (the index of the next one)
    records: u64,
    /// applied events among them (canonical rebuilds fall on multiples of `snapshot_every`)
    applied: u64,
    /// a rebuild is due after the current message
    due: bool,
    base_seed: u64,
    capture: fn(&E) -> EngineState,
    rebuild: fn(&E, &EngineState, u64) -> Result<E, String>,
    /// the controller restored from the state directory has not acknowledged the epoch yet
    pub(super) awaiting_ack: bool,
    pub(super) restored_at: Instant,
    /// why the journal can no longer be written (the service then stops)
    pub(super) failure: Option<String>,
}

impl<E: DurableEngine> Durable<E> {
    pub(super) fn new(engine: &E, mut config: StateConfig) -> Self {
        config.snapshot_every = config.snapshot_every.max(1);
        Self {
            config,
            writer: None,
            records: 0,
            applied: 0,
            due: false,
            base_seed: engine.base_seed(),
            capture: E::capture,
            rebuild: |e, s, seed| e.rebuild(s, seed),
            awaiting_ack: false,
            restored_at: Instant::now(),
            failure: None,
        }
    }
}

fn io_err<'a>(what: &'a str, path: &'a Path) -> impl FnOnce(std::io::Error) -> ServiceError + 'a {
    move |e| ServiceError::State(format!("{what} {}: {e}", path.display()))
}

impl<E: RankingEngine> Core<E> {
    /// Loads the newest whole snapshot of the state directory, replays the journal after it and
    /// opens the journal for appending. Draws the engine's first suggestions (after the rebuild,
    /// before the replay, as a service that never stopped did).
    pub(super) fn recover(&mut self) -> Result<Restored, ServiceError> {
        let Some(d) = self.durable.as_mut() else {
            self.refresh_suggestions();
            return Ok(Restored::default());
        };
        let dir = d.config.dir.clone();
        std::fs::create_dir_all(&dir).map_err(io_err("creating the state directory", &dir))?;
        let (snapshots, segments) = snapshot::list(&dir).map_err(io_err("reading the state directory", &dir))?;
        let mut restored = Restored::default();
        let started = Instant::now();
        let g = *self.engine.geometry();
        let names: Vec<String> = self.engine.instruments().iter().map(|i| i.name.clone()).collect();
        for &n in snapshots.iter().rev() {
            let path = snapshot::snapshot_path(&dir, n);
            let snap = match snapshot::read(&path) {
                Ok(Some(s)) => s,
                Ok(None) | Err(_) => {
                    tracing::warn!(path = %path.display(), "snapshot not whole: skipped");
                    continue;
                }
            };
            if snap.geometry != (g.rows as u64, g.cols as u64, g.cell_size) || snap.instruments != names {
                return Err(ServiceError::State(format!(
                    "{} belongs to another site: a {} x {} grid of {} m cells with instruments {:?}, the scenario has {} x {} of {} m with {:?}",
                    path.display(),
                    snap.geometry.0,
                    snap.geometry.1,
                    snap.geometry.2,
                    snap.instruments,
                    g.rows,
                    g.cols,
                    g.cell_size,
                    names
                )));
            }
            let d = self.durable.as_mut().ok_or(ServiceError::State("durability lost".into()))?;
            self.engine = (d.rebuild)(&self.engine, &snap.engine, snap.seed).map_err(ServiceError::State)?;
            d.records = snap.records;
            d.applied = snap.applied;
            self.holder = (snap.holder != wire_none()).then_some(Holder { host: snap.holder, publisher: None });
            self.next_expected = snap.next_expected;
            self.last_sequence = snap.last_sequence;
            restored.snapshot_records = snap.records;
            break;
        }
        restored.load = started.elapsed();
        self.refresh_suggestions();
        let started = Instant::now();
        // replay the segments that chain on from the snapshot
        let mut append: Option<(PathBuf, u64)> = None;
        for &start in segments.iter().filter(|&&s| s >= restored.snapshot_records) {
            let records = self.durable.as_ref().map_or(0, |d| d.records);
            if start != records {
                return Err(ServiceError::State(format!(
                    "journal segment {} starts at record {start}, but the state before it ends at record {records}",
                    journal::segment_path(&dir, start).display()
                )));
            }
            let path = journal::segment_path(&dir, start);
            let (entries, valid, len) = journal::read_segment(&path).map_err(io_err("reading", &path))?;
            for entry in entries {
                self.replay(entry);
                restored.replayed += 1;
            }
            restored.dropped_bytes += len - valid as u64;
            if len != valid as u64 {
                tracing::warn!(path = %path.display(), dropped = len - valid as u64, "torn journal tail dropped");
            }
            append = Some((path, valid as u64));
        }
        restored.replay = started.elapsed();
        restored.last_sequence = self.last_sequence;
        let d = self.durable.as_mut().ok_or(ServiceError::State("durability lost".into()))?;
        let (path, valid) = append.unwrap_or_else(|| (journal::segment_path(&dir, d.records), 0));
        d.writer = Some(Writer::open(path.clone(), valid, d.config.sync).map_err(io_err("opening", &path))?);
        d.awaiting_ack = self.holder.is_some();
        d.restored_at = Instant::now();
        tracing::info!(
            snapshot = restored.snapshot_records,
            replayed = restored.replayed,
            last_sequence = restored.last_sequence,
            load_ms = restored.load.as_secs_f64() * 1e3,
            replay_ms = restored.replay.as_secs_f64() * 1e3,
            "state restored"
        );
        Ok(restored)
    }

    /// Applies one journal record as the live service did.
    fn replay(&mut self, entry: Entry) {
        match &entry {
            Entry::Applied { sequence, event } => {
                match event.event().map(|e| self.apply(&e)) {
                    Some(Ok(())) => {} // (the suggestions are drawn by the apply, as live)
                    other => tracing::error!(sequence, ?other, "a journaled event does not apply again"),
                }
                (self.next_expected, self.last_sequence) = (Some(sequence + 1), *sequence);
            }
            Entry::Passed { sequence } => {
                // a release request leaves no expected number behind
                self.next_expected = self.holder.map(|_| sequence + 1);
                self.last_sequence = *sequence;
            }
            Entry::Claim { host, sequence } => {
                self.holder = Some(Holder { host: *host, publisher: None });
                (self.next_expected, self.last_sequence) = (Some(sequence + 1), *sequence);
            }
            Entry::Release => (self.holder, self.next_expected) = (None, None),
        }
        if let Some(d) = self.durable.as_mut() {
            d.count(&entry);
        }
        self.rebuild_if_due(false);
    }

    /// Journals one record (before the message's answer), built by `entry` only when a journal
    /// is written (a patch's record holds a copy of its values). `false` when it could not be
    /// written: the service then sends no answer and stops (a restart recovers what was written).
    pub(super) fn journal(&mut self, entry: impl FnOnce() -> Entry) -> bool {
        let Some(d) = self.durable.as_mut() else { return true };
        if d.failure.is_some() {
            return false;
        }
        let Some(w) = d.writer.as_mut() else { return true };
        let entry = entry();
        if let Err(e) = w.append(&entry) {
            let why = format!("writing the journal {}: {e}", w.path.display());
            tracing::error!(%why, "the journal cannot be written: stopping");
            d.failure = Some(why);
            return false;
        }
        d.count(&entry);
        true
    }

    /// After a message: the canonical rebuild and snapshot when `snapshot_every` applied events
    /// have passed (after the message's ranking was filled in, which shows the state before it).
    pub(super) fn after_message(&mut self) {
        self.rebuild_if_due(true);
    }

    fn rebuild_if_due(&mut self, write: bool) {
        let Some(d) = self.durable.as_mut() else { return };
        if !std::mem::take(&mut d.due) {
            return;
        }
        let started = Instant::now();
        let state = (d.capture)(&self.engine);
        let seed = snapshot::seed_at(d.base_seed, d.applied);
        let engine = match (d.rebuild)(&self.engine, &state, seed) {
            Ok(e) => e,
            Err(why) => {
                tracing::error!(%why, "canonical rebuild failed: stopping");
                d.failure = Some(why);
                return;
            }
        };
        let (records, applied, dir) = (d.records, d.applied, d.config.dir.clone());
        let old = self.versions();
        self.engine = engine;
        // published versions keep increasing across the replacement
        let new = [self.engine.executed_version(), self.engine.pending_version()];
        for i in 0..2 {
            self.version_offset[i] = old[i].wrapping_add(1).wrapping_sub(new[i]);
            self.dirty[i].add(None);
        }
        self.refresh_suggestions();
        if !write {
            return;
        }
        let g = *self.engine.geometry();
        let snap = Snapshot {
            records,
            applied,
            geometry: (g.rows as u64, g.cols as u64, g.cell_size),
            instruments: self.engine.instruments().iter().map(|i| i.name.clone()).collect(),
            seed,
            engine: state,
            holder: self.holder.map_or(wire_none(), |h| h.host),
            next_expected: self.next_expected,
            last_sequence: self.last_sequence,
        };
        let result = snapshot::write(&dir, &snap).and_then(|path| {
            let d = self.durable.as_mut().ok_or_else(|| std::io::Error::other("durability lost"))?;
            d.writer = Some(Writer::open(journal::segment_path(&dir, records), 0, d.config.sync)?);
            if !d.config.keep_all {
                prune(&dir, records)?;
            }
            Ok(path)
        });
        match result {
            Ok(path) => tracing::info!(
                path = %path.display(),
                applied,
                ms = started.elapsed().as_secs_f64() * 1e3,
                "snapshot written (canonical rebuild)"
            ),
            // the journal goes on in the old segment; a restart replays across this point
            Err(e) => tracing::warn!(error = %e, records, "snapshot not written"),
        }
    }

    /// Acknowledges the epoch for `host`: true when `host` is the restored controller (or
    /// controls the instance anyway).
    pub(super) fn acknowledge(&mut self, host: u64) -> bool {
        if self.holder.is_none_or(|h| h.host != host) {
            return false;
        }
        if let Some(d) = self.durable.as_mut() {
            d.awaiting_ack = false;
        }
        true
    }

    /// Is the restored controller's acknowledgement still awaited?
    pub(super) fn awaiting_ack(&self) -> bool {
        self.durable.as_ref().is_some_and(|d| d.awaiting_ack)
    }

    /// Has a restored claim (no publisher known yet) outlived its grace?
    pub(super) fn restored_claim_lapsed(&self) -> bool {
        self.durable.as_ref().is_none_or(|d| d.restored_at.elapsed() >= RESTORED_CLAIM_GRACE)
    }

    /// Why the journal can no longer be written, if it cannot.
    pub(super) fn durable_failure(&self) -> Option<&str> {
        self.durable.as_ref().and_then(|d| d.failure.as_deref())
    }

    /// `DESCRIPTOR_FLAG_*` bits.
    pub(super) fn descriptor_flags(&self) -> u16 {
        match &self.durable {
            None => 0,
            Some(d) if d.awaiting_ack => {
                covrank_ipc_types::DESCRIPTOR_FLAG_DURABLE | covrank_ipc_types::DESCRIPTOR_FLAG_AWAITING_ACK
            }
            Some(_) => covrank_ipc_types::DESCRIPTOR_FLAG_DURABLE,
        }
    }
}

impl<E> Durable<E> {
    fn count(&mut self, entry: &Entry) {
        self.records += 1;
        if matches!(entry, Entry::Applied { .. }) {
            self.applied += 1;
            self.due = self.applied.is_multiple_of(self.config.snapshot_every);
        }
    }
}

fn wire_none() -> u64 {
    covrank_ipc_types::NO_HOST
}

/// Removes what a restart no longer needs once the snapshot at `records` is whole: snapshots
/// before the previous one, and journal segments before the previous snapshot.
fn prune(dir: &Path, records: u64) -> std::io::Result<()> {
    let (snapshots, segments) = snapshot::list(dir)?;
    let keep_from = snapshots.iter().rev().find(|&&n| n < records).copied().unwrap_or(0);
    for n in snapshots.into_iter().filter(|&n| n < keep_from) {
        std::fs::remove_file(snapshot::snapshot_path(dir, n))?;
    }
    for n in segments.into_iter().filter(|&n| n < keep_from) {
        std::fs::remove_file(journal::segment_path(dir, n))?;
    }
    Ok(())
}
