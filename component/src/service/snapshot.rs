//! Snapshots of a durable service: the logical state (terrain, priority, every live observation
//! with its state, who controls the instance and the last sequence number), written every
//! `snapshot_every` journal records, and the engine rebuilt from one.
//!
//! # Canonical rebuilds
//!
//! The engine keeps contributions and scores as running sums whose last bits depend on the path
//! that led to a state, so an engine rebuilt from a snapshot's logical state is equal to the one
//! that wrote it in every matrix cell but not necessarily in the last bit of every contribution.
//! A service that writes a snapshot therefore replaces its own engine by the one rebuilt from it
//! (a compaction point): the state after record n is then a function of the records alone, the
//! same in a service that never stopped and in one that restarted from any snapshot and replayed
//! the journal after it. The rebuild costs what building the scenario's observations costs
//! (an overlay per observation); `snapshot_every` trades it against the replay after a crash.
//! A rebuild draws a fresh seed for the probabilistic picks from the base seed and the record
//! index, so the suggestions after it depend on the index alone too.
//!
//! # Files
//!
//! `snapshot-<N>.bin` (N, 20 digits: the journal records it covers): the bytes `CVRSNAP1`, the
//! payload length (u64 LE), its CRC-32 (u32 LE), then the postcard-encoded [`Snapshot`]. Written
//! to `snapshot-<N>.tmp`, synced, renamed, and the directory synced: a snapshot is either whole
//! or absent. A restart takes the newest snapshot that reads back whole and whose geometry and
//! instruments match the scenario's.

use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::adapter::{CoverageEngine, Event, ObsState, ObservationSpec, RankingEngine};
use crate::engine::grid::{CellWindow, Grid, GridPatch};
use crate::engine::math::Point2;
use crate::observation::Observation;

const MAGIC: &[u8; 8] = b"CVRSNAP1";

/// One live observation of a snapshot (postcard writes the observation's fields, then the
/// state, as one flat record).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservationRecord {
    /// the observation
    pub observation: Observation,
    /// 0 requested, 1 pending, 2 committed, 3 executed
    pub state: u8,
}

/// The logical state of an engine: what a rebuild needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EngineState {
    /// working-grid terrain, row-major (NaN = unknown)
    pub terrain: Vec<f32>,
    /// priority weights, row-major
    pub priority: Vec<f32>,
    /// every live observation, by id
    pub observations: Vec<ObservationRecord>,
}

/// A snapshot file's content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// journal records it covers (the index of the first record after it)
    pub records: u64,
    /// applied events among them
    pub applied: u64,
    /// working-grid rows and columns, cell size (checked against the scenario on restart)
    pub geometry: (u64, u64, f64),
    /// instrument names by index (checked likewise)
    pub instruments: Vec<String>,
    /// the seed of the probabilistic picks the rebuilt engine starts from
    pub seed: u64,
    /// the engine's logical state
    pub engine: EngineState,
    /// the host in control (0: none)
    pub holder: u64,
    /// the controller's next expected sequence number, if any
    pub next_expected: Option<u64>,
    /// the last sequence number handled
    pub last_sequence: u64,
}

/// An engine a durable service can snapshot and rebuild.
pub trait DurableEngine: RankingEngine + Sized {
    /// The logical state.
    fn capture(&self) -> EngineState;
    /// A new engine with this engine's instruments and configuration, the given picks seed, and
    /// `state`.
    fn rebuild(&self, state: &EngineState, seed: u64) -> Result<Self, String>;
    /// The seed of the probabilistic picks this engine was configured with.
    fn base_seed(&self) -> u64;
}

fn state_code(s: ObsState) -> u8 {
    match s {
        ObsState::Requested => 0,
        ObsState::Pending => 1,
        ObsState::Committed => 2,
        ObsState::Executed => 3,
    }
}

impl DurableEngine for CoverageEngine {
    fn capture(&self) -> EngineState {
        EngineState {
            terrain: self.terrain().data().to_vec(),
            priority: self.priority().data().to_vec(),
            observations: CoverageEngine::observations(self)
                .into_iter()
                .map(|(s, state)| ObservationRecord { observation: Observation::from(&s), state: state_code(state) })
                .collect(),
        }
    }

    /// Adds every observation in id order, then schedules, commits and executes them (each in id
    /// order). An observation whose ground a patch made unknown cannot be added on it: its
    /// ground cell is given height 0 for the adds and set unknown again by a one-cell patch
    /// after them (which leaves it covering nothing, as before).
    fn rebuild(&self, state: &EngineState, seed: u64) -> Result<Self, String> {
        let g = *self.geometry();
        let mut terrain = Grid::from_vec(g, state.terrain.clone()).map_err(|e| format!("snapshot terrain: {e}"))?;
        let priority = Grid::from_vec(g, state.priority.clone()).map_err(|e| format!("snapshot priority: {e}"))?;
        let mut unknown_ground = Vec::new();
        for o in &state.observations {
            if let Some((r, c)) = g.cell_of(&Point2::new(o.observation.x, o.observation.y))
                && terrain.at(r, c).is_nan()
                && !unknown_ground.contains(&(r, c))
            {
                terrain.set(r, c, 0.0);
                unknown_ground.push((r, c));
            }
        }
        let config = crate::engine::EngineConfig { seed, ..*self.config() };
        let mut engine = CoverageEngine::new(terrain, priority, self.instruments().to_vec(), config)
            .map_err(|e| format!("rebuilding the engine: {e}"))?;
        let apply = |engine: &mut CoverageEngine, e: Event| {
            CoverageEngine::apply(engine, &e).map_err(|err| format!("rebuilding {e:?}: {err}"))
        };
        for o in &state.observations {
            let spec = ObservationSpec::from(o.observation);
            apply(&mut engine, Event::Add(spec))?;
        }
        type Step = fn(u32) -> Event;
        let steps: [(u8, Step); 3] = [(1, Event::Schedule), (2, Event::Commit), (3, Event::Execute)];
        for (from, step) in steps {
            for o in state.observations.iter().filter(|o| o.state >= from) {
                apply(&mut engine, step(o.observation.id))?;
            }
        }
        for (row0, col0) in unknown_ground {
            let window = CellWindow { row0, col0, rows: 1, cols: 1 };
            apply(&mut engine, Event::TerrainPatch(GridPatch { window, values: vec![f32::NAN] }))?;
        }
        Ok(engine)
    }

    fn base_seed(&self) -> u64 {
        self.config().seed
    }
}

/// The picks seed of the engine rebuilt at record `records`.
pub fn seed_at(base: u64, records: u64) -> u64 {
    // splitmix64 of the index, mixed into the base
    let mut z = records.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    base ^ z ^ (z >> 31)
}

/// The path of the snapshot covering `records` records.
pub fn snapshot_path(dir: &Path, records: u64) -> PathBuf {
    dir.join(format!("snapshot-{records:020}.bin"))
}

/// Writes a snapshot atomically (temporary file, sync, rename, directory sync).
pub fn write(dir: &Path, snapshot: &Snapshot) -> std::io::Result<PathBuf> {
    let payload = postcard::to_stdvec(snapshot).map_err(std::io::Error::other)?;
    let path = snapshot_path(dir, snapshot.records);
    let tmp = path.with_extension("tmp");
    let mut f = File::create(&tmp)?;
    f.write_all(MAGIC)?;
    f.write_all(&(payload.len() as u64).to_le_bytes())?;
    f.write_all(&crc32fast::hash(&payload).to_le_bytes())?;
    f.write_all(&payload)?;
    f.sync_all()?;
    drop(f);
    std::fs::rename(&tmp, &path)?;
    File::open(dir)?.sync_all()?;
    Ok(path)
}

/// Reads a snapshot back; `None` when it is not whole (wrong magic, length or checksum, or it
/// does not decode).
pub fn read(path: &Path) -> std::io::Result<Option<Snapshot>> {
    let mut bytes = Vec::new();
    File::open(path)?.read_to_end(&mut bytes)?;
    Ok(decode(&bytes))
}

/// A snapshot file's bytes back into the snapshot; `None` when they are not whole (wrong magic,
/// length or checksum, or a payload that does not decode).
pub fn decode(bytes: &[u8]) -> Option<Snapshot> {
    let (head, rest) = bytes.split_at_checked(20)?;
    if &head[..8] != MAGIC {
        return None;
    }
    let len = u64::from_le_bytes(head[8..16].try_into().unwrap_or([0xFF; 8]));
    let crc = u32::from_le_bytes(head[16..20].try_into().unwrap_or([0; 4]));
    if len != rest.len() as u64 || crc32fast::hash(rest) != crc {
        return None;
    }
    decode_payload(rest)
}

/// The payload of a snapshot file (what follows magic, length and checksum).
pub fn decode_payload(payload: &[u8]) -> Option<Snapshot> {
    postcard::from_bytes(payload).ok()
}

/// The record counts of the snapshots and journal segments in `dir`, each sorted.
pub fn list(dir: &Path) -> std::io::Result<(Vec<u64>, Vec<u64>)> {
    let (mut snapshots, mut segments) = (Vec::new(), Vec::new());
    for entry in std::fs::read_dir(dir)? {
        let name = entry?.file_name();
        let name = name.to_string_lossy();
        let number = |prefix: &str, suffix: &str| {
            name.strip_prefix(prefix).and_then(|n| n.strip_suffix(suffix)).and_then(|n| n.parse::<u64>().ok())
        };
        if let Some(n) = number("snapshot-", ".bin") {
            snapshots.push(n);
        } else if let Some(n) = number("journal-", ".log") {
            segments.push(n);
        }
    }
    snapshots.sort_unstable();
    segments.sort_unstable();
    Ok((snapshots, segments))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::{EngineConfig, Scenario};

    fn engine() -> CoverageEngine {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/scenarios/small.toml");
        Scenario::load(&path).expect("scenario").build(&EngineConfig::default()).expect("engine")
    }

    #[test]
    fn a_rebuild_has_the_same_state_and_a_rebuild_of_it_the_same_bits() {
        let mut e = engine();
        let ids: Vec<u32> = e.observations().iter().map(|(s, _)| s.id).collect();
        let _ = CoverageEngine::apply(&mut e, &Event::Schedule(ids[0]));
        let _ = CoverageEngine::apply(&mut e, &Event::Schedule(ids[1]));
        let _ = CoverageEngine::apply(&mut e, &Event::Commit(ids[1]));
        // unknown ground under an observation
        let (r, c) = e.geometry().cell_of(&e.observations()[2].0.position).expect("inside");
        let hole = GridPatch { window: CellWindow { row0: r, col0: c, rows: 1, cols: 1 }, values: vec![f32::NAN] };
        CoverageEngine::apply(&mut e, &Event::TerrainPatch(hole)).expect("patch");
        let state = e.capture();
        let a = e.rebuild(&state, 5).expect("rebuild");
        assert_eq!(bits(&a.capture()), bits(&state), "same logical state");
        assert_eq!(a.executed_matrix().data(), e.executed_matrix().data());
        assert_eq!(a.pending_matrix().data(), e.pending_matrix().data());
        let b = a.rebuild(&a.capture(), 5).expect("rebuild again");
        assert_eq!(b.snapshot(), a.snapshot(), "a rebuild is a function of the logical state");
    }

    fn bits(s: &EngineState) -> (Vec<u32>, Vec<u32>, &[ObservationRecord]) {
        let b = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect();
        (b(&s.terrain), b(&s.priority), &s.observations)
    }

    /// A snapshot of `engine` with fixed bookkeeping.
    fn snapshot(engine: EngineState) -> Snapshot {
        Snapshot {
            records: 42,
            applied: 40,
            geometry: (1, 2, 0.5),
            instruments: vec!["navcam".into()],
            seed: 3,
            engine,
            holder: 9,
            next_expected: Some(17),
            last_sequence: 16,
        }
    }

    #[test]
    fn snapshots_are_whole_or_refused() {
        let dir = std::env::temp_dir().join(format!("covrank-snapshot-unit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let e = engine();
        let s = snapshot(e.capture());
        let path = write(&dir, &s).expect("write");
        let back = read(&path).expect("read").expect("whole");
        assert_eq!(back.records, 42);
        assert_eq!(back.engine.observations, s.engine.observations);
        assert_eq!(list(&dir).expect("list"), (vec![42], vec![]));
        let mut bytes = std::fs::read(&path).expect("bytes");
        bytes.truncate(bytes.len() - 1);
        std::fs::write(&path, &bytes).expect("truncate");
        assert_eq!(read(&path).expect("read"), None, "a truncated snapshot is refused");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The payload bytes of a snapshot written before its observation record shared its type
    /// with the journal and the client: the encoding must not move, or old state directories
    /// stop reading back.
    #[test]
    fn the_payload_encoding_is_that_of_snapshots_already_written() {
        let old = "2a280102000000000000e03f01066e617663616d03010000803f010000003f010301000000000000f83f0000\
                   0000000002c0000000000080564000000000000000400209011110";
        let observation = Observation { id: 3, instrument: 1, x: 1.5, y: -2.25, azimuth_deg: 90.0, cost: 2.0 };
        let s = snapshot(EngineState {
            terrain: vec![1.0],
            priority: vec![0.5],
            observations: vec![ObservationRecord { observation, state: 2 }],
        });
        let hex: String = postcard::to_stdvec(&s).expect("encode").iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex, old);
    }
}
