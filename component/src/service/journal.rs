//! The journal of a durable service: one record per sequenced message of the controlling host
//! and per change of control, appended in the order the service handled them.
//!
//! # Format
//!
//! A journal is a series of segments `journal-<N>.log` (N, 20 digits: the index of the segment's
//! first record, which is the index of the snapshot it follows, 0 for the scenario itself). A
//! record is framed as `[length: u32 LE][CRC-32 of the payload: u32 LE][payload]`, the payload a
//! postcard-encoded [`Entry`]. Reading stops at the first frame that is incomplete, longer than
//! [`MAX_RECORD`], fails its checksum or does not decode: a torn last record (the service was
//! killed while writing it) is detected and dropped, and the segment is truncated to its last
//! whole record before anything is appended.
//!
//! # What is recorded, and when
//!
//! * an applied event or grid: the engine event itself (so a replay applies exactly what was
//!   applied; the wire decoding is not repeated);
//! * a sequenced message that changed nothing (refused, or a request): its number only, so the
//!   last applied sequence number stays exact;
//! * a granted claim (host, baseline number) and a release.
//!
//! A record is written after the engine applied the message and before its answer is sent: a
//! message whose answer a host received is in the journal, and a message the service applied but
//! did not answer is either in the journal (the restart announces it as applied) or was lost with
//! the process before its record, together with its effect (the host sends it again).
//!
//! # Sync policy
//!
//! [`SyncPolicy::Os`] (the default) writes every record with one `write` before the answer and
//! leaves the flush to the kernel: every record survives a crash of the service process
//! (SIGKILL, a panic, the OOM killer: the kernel holds the data), but a kernel crash or power
//! failure loses what the kernel had not written back yet (Linux: dirty pages older than
//! `vm.dirty_expire_centisecs`, 30 s by default). [`SyncPolicy::PerMessage`] calls
//! `fdatasync` after every record, before the answer: nothing answered is lost even to a power
//! failure.
//!
//! Measured on the development VM (ext4 on a virtio disk, a machine shared with other builds):
//! a 120-byte record costs about 0.7 us with `write` alone and 5.4 ms with `write` +
//! `fdatasync` (`dd bs=120 count=3000`, with and without `oflag=dsync`), against an event ->
//! ranking round trip of tens of microseconds. Per-message syncing would make the disk, not
//! the engine or the transport, the latency of every event, hence the default; a deployment
//! that must survive power loss without the host's help chooses `PerMessage`.

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::adapter::{Event, ObservationSpec};
use crate::engine::grid::{CellWindow, GridPatch};
use crate::observation::Observation;

/// Largest payload a record may claim (a full grid of the largest working grid the engine
/// takes, with room): a longer length field is a torn or corrupt frame.
pub const MAX_RECORD: usize = 1 << 31;

/// When the journal is flushed to the device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SyncPolicy {
    /// `fdatasync` after every record, before the answer is sent.
    PerMessage,
    /// Write only; the kernel writes back (survives a killed service, not a power failure).
    #[default]
    Os,
}

/// One journal record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Entry {
    /// An applied engine event, from the message numbered `sequence`.
    Applied {
        /// the host's sequence number
        sequence: u64,
        /// what was applied
        event: EventRecord,
    },
    /// A sequenced message that changed nothing (refused, or a request).
    Passed {
        /// the host's sequence number
        sequence: u64,
    },
    /// Control granted to `host`; `sequence` (the claim's number) is its baseline.
    Claim {
        /// the host now in control
        host: u64,
        /// the claim's sequence number
        sequence: u64,
    },
    /// Control released (by the host, or because its node died).
    Release,
}

/// An engine event as journaled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum EventRecord {
    /// a new observation (postcard writes its fields in order, as a struct variant would)
    Add(Observation),
    /// a lifecycle step of observation `id` (1 schedule, 2 unschedule, 3 commit, 4 execute,
    /// 5 rescind, 6 withdraw)
    Step {
        /// which step
        step: u8,
        /// the observation
        id: u32,
    },
    /// a terrain (`priority == false`) or priority patch
    Patch {
        /// priority or terrain
        priority: bool,
        /// first row
        row0: u64,
        /// first column
        col0: u64,
        /// rows
        rows: u64,
        /// columns
        cols: u64,
        /// row-major values
        values: Vec<f32>,
    },
}

impl EventRecord {
    /// The record of an engine event.
    pub fn of(event: &Event) -> Self {
        let step = |step, id| EventRecord::Step { step, id };
        let patch = |priority, p: &GridPatch<f32>| EventRecord::Patch {
            priority,
            row0: p.window.row0 as u64,
            col0: p.window.col0 as u64,
            rows: p.window.rows as u64,
            cols: p.window.cols as u64,
            values: p.values.clone(),
        };
        match event {
            Event::Add(s) => EventRecord::Add(Observation::from(s)),
            Event::Schedule(id) => step(1, *id),
            Event::Unschedule(id) => step(2, *id),
            Event::Commit(id) => step(3, *id),
            Event::Execute(id) => step(4, *id),
            Event::Rescind(id) => step(5, *id),
            Event::Withdraw(id) => step(6, *id),
            Event::TerrainPatch(p) => patch(false, p),
            Event::PriorityPatch(p) => patch(true, p),
        }
    }

    /// The engine event again (`None` for a step code this build does not know).
    pub fn event(&self) -> Option<Event> {
        Some(match self {
            EventRecord::Add(o) => Event::Add(ObservationSpec::from(*o)),
            EventRecord::Step { step, id } => match step {
                1 => Event::Schedule(*id),
                2 => Event::Unschedule(*id),
                3 => Event::Commit(*id),
                4 => Event::Execute(*id),
                5 => Event::Rescind(*id),
                6 => Event::Withdraw(*id),
                _ => return None,
            },
            EventRecord::Patch { priority, row0, col0, rows, cols, values } => {
                let u = |v: u64| usize::try_from(v).ok();
                let window = CellWindow { row0: u(*row0)?, col0: u(*col0)?, rows: u(*rows)?, cols: u(*cols)? };
                let patch = GridPatch { window, values: values.clone() };
                if *priority { Event::PriorityPatch(patch) } else { Event::TerrainPatch(patch) }
            }
        })
    }
}

/// The frame of one entry.
pub fn frame(entry: &Entry) -> Result<Vec<u8>, std::io::Error> {
    let payload = postcard::to_stdvec(entry).map_err(std::io::Error::other)?;
    let len = u32::try_from(payload.len()).map_err(|_| std::io::Error::other("journal record too long"))?;
    let mut out = Vec::with_capacity(8 + payload.len());
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// The whole records of `bytes`, and the length of the prefix they take (the rest is a torn or
/// corrupt tail).
pub fn parse(bytes: &[u8]) -> (Vec<Entry>, usize) {
    let mut entries = Vec::new();
    let mut at = 0usize;
    while let Some(head) = bytes.get(at..at + 8) {
        let len = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
        let crc = u32::from_le_bytes([head[4], head[5], head[6], head[7]]);
        if len > MAX_RECORD {
            break;
        }
        let Some(payload) = bytes.get(at + 8..at + 8 + len) else { break };
        if crc32fast::hash(payload) != crc {
            break;
        }
        let Some(entry) = decode_record(payload) else { break };
        entries.push(entry);
        at += 8 + len;
    }
    (entries, at)
}

/// One record's payload (what follows its length and checksum) as an entry, `None` when it does
/// not decode.
pub fn decode_record(payload: &[u8]) -> Option<Entry> {
    postcard::from_bytes(payload).ok()
}

/// The path of the segment starting at record `start`.
pub fn segment_path(dir: &Path, start: u64) -> PathBuf {
    dir.join(format!("journal-{start:020}.log"))
}

/// Reads a segment: its whole records and the length they take.
pub fn read_segment(path: &Path) -> std::io::Result<(Vec<Entry>, usize, u64)> {
    let mut bytes = Vec::new();
    File::open(path)?.read_to_end(&mut bytes)?;
    let (entries, valid) = parse(&bytes);
    Ok((entries, valid, bytes.len() as u64))
}

/// The open segment records are appended to.
#[derive(Debug)]
pub struct Writer {
    file: File,
    sync: SyncPolicy,
    /// the segment's path (for messages)
    pub path: PathBuf,
}

impl Writer {
    /// Opens (or creates) a segment for appending, truncated to `valid` bytes (dropping a torn
    /// tail).
    pub fn open(path: PathBuf, valid: u64, sync: SyncPolicy) -> std::io::Result<Self> {
        let file = OpenOptions::new().create(true).append(true).open(&path)?;
        if file.metadata()?.len() != valid {
            file.set_len(valid)?;
            file.sync_all()?;
        }
        Ok(Self { file, sync, path })
    }

    /// Appends one record (and syncs it, by the policy).
    pub fn append(&mut self, entry: &Entry) -> std::io::Result<()> {
        self.file.write_all(&frame(entry)?)?;
        if self.sync == SyncPolicy::PerMessage {
            self.file.sync_data()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::lifecycle::Transition;

    fn entries() -> Vec<Entry> {
        vec![
            Entry::Claim { host: 7, sequence: 1 },
            Entry::Applied {
                sequence: 2,
                event: EventRecord::Add(Observation {
                    id: 3,
                    instrument: 1,
                    x: 1.5,
                    y: -2.25,
                    azimuth_deg: 90.0,
                    cost: 1.0,
                }),
            },
            Entry::Passed { sequence: 3 },
            Entry::Applied {
                sequence: 4,
                event: EventRecord::Patch {
                    priority: false,
                    row0: 1,
                    col0: 2,
                    rows: 1,
                    cols: 2,
                    values: vec![f32::NAN, 3.5],
                },
            },
            Entry::Release,
        ]
    }

    #[test]
    fn records_round_trip_and_every_torn_tail_is_dropped() {
        let all = entries();
        let mut bytes = Vec::new();
        let mut ends = vec![0];
        for e in &all {
            bytes.extend(frame(e).expect("frame"));
            ends.push(bytes.len());
        }
        let (back, valid) = parse(&bytes);
        assert_eq!(valid, bytes.len());
        assert_eq!(format!("{back:?}"), format!("{all:?}"), "NaN kept bit for bit in Debug form");
        // cut anywhere: exactly the whole records before the cut survive
        for cut in 0..bytes.len() {
            let (got, valid) = parse(&bytes[..cut]);
            let whole = ends.iter().rposition(|&e| e <= cut).expect("0 is an end");
            assert_eq!((got.len(), valid), (whole, ends[whole]), "cut at {cut}");
        }
        // a flipped bit in a payload stops reading there
        let mut bad = bytes.clone();
        bad[ends[2] + 9] ^= 0x10;
        assert_eq!(parse(&bad).0.len(), 2);
    }

    #[test]
    fn event_records_give_back_the_engine_event() {
        let patch = GridPatch { window: CellWindow { row0: 0, col0: 1, rows: 1, cols: 1 }, values: vec![0.5] };
        for e in Transition::ALL.map(|t| t.event(4)).into_iter().chain([Event::PriorityPatch(patch)]) {
            assert_eq!(EventRecord::of(&e).event(), Some(e));
        }
        assert_eq!(EventRecord::Step { step: 9, id: 1 }.event(), None);
    }

    /// The bytes of a journal written before the add record shared its type with the snapshots
    /// and the client ([`Observation`]): the encoding must not move, or old state directories
    /// stop reading back.
    #[test]
    fn the_record_encoding_is_that_of_journals_already_written() {
        let old = "25000000d2155b3f0002000301000000000000f83f00000000000002c00000000000805640000000000000f03f\
                   050000001ae1731a0004010309";
        let add = Observation { id: 3, instrument: 1, x: 1.5, y: -2.25, azimuth_deg: 90.0, cost: 1.0 };
        let mut hex = String::new();
        for e in [
            Entry::Applied { sequence: 2, event: EventRecord::Add(add) },
            Entry::Applied { sequence: 4, event: EventRecord::Step { step: 3, id: 9 } },
        ] {
            for b in frame(&e).expect("frame") {
                hex.push_str(&format!("{b:02x}"));
            }
        }
        assert_eq!(hex, old);
    }
}
