//! The fuzz targets' bodies (`fuzz/src/bodies.rs`) on stable: each runs over the seeds (the
//! shipped DEMs and scenarios, `fuzz/seeds/`; the service decoders' seeds are written by
//! [`the_service_decoder_seeds_are_current`] from the fuzz site's own messages, journal and
//! snapshot), over the fuzzers' corpus when one is present
//! (`fuzz/corpus/<target>/`), and over seeded mutations of the seeds (bytes flipped, truncated,
//! spliced), so the same checks hold in every `cargo test`.

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[path = "../fuzz/src/bodies.rs"]
#[allow(dead_code)]
mod bodies;

/// A body and the directories (under the repository) whose files seed it.
type Target = (&'static str, fn(&[u8]), &'static [&'static str]);

const TARGETS: [Target; 8] = [
    ("geotiff", bodies::geotiff, &["tests/data", "fuzz/seeds/geotiff"]),
    ("ascii_grid", bodies::ascii_grid, &["fuzz/seeds/ascii"]),
    ("raw_sidecar", bodies::raw_sidecar, &["fuzz/seeds/raw"]),
    ("scenario", bodies::scenario, &["examples/scenarios"]),
    ("wire_event", bodies::wire_event, &["fuzz/seeds/wire_event"]),
    ("wire_grid", bodies::wire_grid, &["fuzz/seeds/wire_grid"]),
    ("journal", bodies::journal, &["fuzz/seeds/journal"]),
    ("snapshot", bodies::snapshot, &["fuzz/seeds/snapshot"]),
];

/// Mutations per seed file.
const MUTATIONS: usize = 200;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The files of `dir` (none when it does not exist), skipping large ones.
fn files(dir: &Path) -> Vec<Vec<u8>> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_file()).collect();
    paths.sort();
    paths
        .into_iter()
        .filter(|p| std::fs::metadata(p).is_ok_and(|m| m.len() <= 128 * 1024))
        .map(|p| std::fs::read(&p).expect("readable"))
        .collect()
}

/// `seed` with a few random edits: byte flips, a truncation, a duplicated slice, a 0 / 0xFF run.
fn mutate(seed: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut v = seed.to_vec();
    for _ in 0..rng.random_range(1..6) {
        if v.is_empty() {
            v.push(rng.random());
            continue;
        }
        let at = rng.random_range(0..v.len());
        match rng.random_range(0..5) {
            0 => v[at] ^= 1 << rng.random_range(0..8),
            1 => v[at] = rng.random(),
            2 => v.truncate(at),
            3 => {
                let end = (at + rng.random_range(1..64)).min(v.len());
                let slice = v[at..end].to_vec();
                let to = rng.random_range(0..v.len());
                v.splice(to..to, slice);
            }
            _ => {
                let fill = if rng.random() { 0 } else { 0xFF };
                let end = (at + rng.random_range(1..9)).min(v.len());
                v[at..end].fill(fill);
            }
        }
    }
    v
}

#[test]
fn every_fuzz_target_body_holds_on_the_seeds_the_corpus_and_their_mutations() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
    for (name, body, dirs) in TARGETS {
        let seeds: Vec<Vec<u8>> = dirs.iter().flat_map(|d| files(&root().join(d))).collect();
        assert!(!seeds.is_empty(), "{name}: no seeds in {dirs:?}");
        let corpus = files(&root().join("fuzz/corpus").join(name));
        for input in seeds.iter().chain(&corpus) {
            body(input);
        }
        for seed in &seeds {
            for _ in 0..MUTATIONS {
                body(&mutate(seed, &mut rng));
            }
        }
        // every body also sees every other target's seeds
        for (_, other, other_dirs) in TARGETS {
            for input in other_dirs.iter().flat_map(|d| files(&root().join(d))) {
                other(&input);
                body(&input);
            }
        }
    }
}

#[test]
fn the_seeds_are_accepted_where_they_are_valid() {
    // the seeds exercise the parsers' success paths, not only their refusals
    let limits = bodies::LIMITS;
    let tif = std::fs::read(root().join("tests/data/volcano_maungawhau_10m.tif")).expect("volcano");
    assert!(covrank_component::engine::terrain::geotiff::read_geotiff_bytes(&tif, &limits).is_ok());
    let asc = std::fs::read(root().join("fuzz/seeds/ascii/small.asc")).expect("ascii seed");
    assert!(covrank_component::engine::terrain::read_ascii_grid_bytes(&asc, &limits).is_ok());
    let raw = std::fs::read(root().join("fuzz/seeds/raw/small")).expect("raw seed");
    let at = raw.iter().position(|&b| b == 0).expect("a NUL after the sidecar");
    let grid = covrank_component::engine::terrain::read_raw_f32_bytes(&raw[..at], &raw[at + 1..], &limits)
        .expect("raw seed reads");
    assert_eq!(grid.data().iter().filter(|v| v.is_nan()).count(), 2, "nodata and NaN are unknown");
    for s in ["examples/scenarios/small.toml", "examples/scenarios/demo_small.toml"] {
        let text = std::fs::read_to_string(root().join(s)).expect("scenario");
        assert!(covrank_component::engine::scenario::Scenario::from_toml_str(&text).is_ok(), "{s}");
    }
}

/// The service decoders' seeds: what a host sends and what a restart reads on the fuzz site, as
/// (directory under `fuzz/seeds`, file name, bytes).
fn service_decoder_seeds() -> Vec<(&'static str, &'static str, Vec<u8>)> {
    use covrank_component::engine::grid::{CellWindow, GridPatch};
    use covrank_component::engine::math::Point2;
    use covrank_component::service::adapter::{Event, ObservationSpec};
    use covrank_component::service::journal::{self, Entry, EventRecord};
    use covrank_component::service::snapshot::{self, DurableEngine, Snapshot};
    use covrank_ipc_types as wire;
    use zerocopy::IntoBytes;

    let event = |kind: u16, id: u32| wire::ObservationEvent {
        sequence: 7,
        host: 0x5eed,
        x: 6.5,
        y: 3.25,
        azimuth_deg: 120.0,
        cost: 2.0,
        id,
        kind,
        instrument: 1,
    };
    let request = wire::Request { sequence: 8, host: 0x5eed, kind: wire::REQUEST_FULL_RANKING, _pad: [0; 6] };
    let with_request = |e: wire::ObservationEvent| [e.as_bytes(), request.as_bytes()].concat();
    let grid = |kind: u16, scope: u16, (row0, col0, rows, cols): (u32, u32, u32, u32), value: f32| {
        let mut h = wire::GridHeader { sequence: 9, host: 0x5eed, version: 1, cell_size: 0.5, ..Default::default() };
        (h.row0, h.col0, h.rows, h.cols, h.kind, h.scope) = (row0, col0, rows, cols, kind, scope);
        let mut bytes = h.as_bytes().to_vec();
        for k in 0..rows * cols {
            bytes.extend_from_slice(&(value + k as f32 * 0.001).to_le_bytes());
        }
        bytes
    };
    let mut seeds = vec![
        ("wire_event", "add.bin", with_request(event(wire::EVENT_ADD, 9))),
        ("wire_event", "schedule.bin", with_request(event(wire::EVENT_SCHEDULE, 1))),
        ("wire_event", "execute.bin", with_request(event(wire::EVENT_EXECUTE, 3))),
        ("wire_event", "withdraw.bin", with_request(event(wire::EVENT_WITHDRAW, 2))),
        ("wire_grid", "terrain_patch.bin", grid(wire::GRID_TERRAIN, wire::GRID_PATCH, (2, 5, 3, 4), 1.5)),
        ("wire_grid", "priority_patch.bin", grid(wire::GRID_PRIORITY, wire::GRID_PATCH, (10, 0, 2, 24), 0.25)),
        ("wire_grid", "priority_full.bin", grid(wire::GRID_PRIORITY, wire::GRID_FULL, (0, 0, 24, 24), 0.1)),
    ];
    let spec = ObservationSpec { id: 9, instrument: 0, position: Point2::new(7.0, 5.0), azimuth_deg: 0.0, cost: 1.0 };
    let patch = GridPatch { window: CellWindow { row0: 4, col0: 4, rows: 2, cols: 3 }, values: vec![0.5; 6] };
    let entries = [
        Entry::Claim { host: 0x5eed, sequence: 1 },
        Entry::Applied { sequence: 2, event: EventRecord::of(&Event::Add(spec)) },
        Entry::Applied { sequence: 3, event: EventRecord::of(&Event::Schedule(9)) },
        Entry::Applied { sequence: 4, event: EventRecord::of(&Event::TerrainPatch(patch.clone())) },
        Entry::Applied { sequence: 5, event: EventRecord::of(&Event::PriorityPatch(patch)) },
        Entry::Applied { sequence: 6, event: EventRecord::of(&Event::Execute(9)) },
        Entry::Passed { sequence: 7 },
        Entry::Release,
    ];
    let segment: Vec<u8> = entries.iter().flat_map(|e| journal::frame(e).expect("a record frames")).collect();
    seeds.push(("journal", "segment.log", segment));
    let engine = bodies::fuzz_engine();
    let snap = Snapshot {
        records: 8,
        applied: 5,
        geometry: (24, 24, 0.5),
        instruments: vec!["navcam".into(), "pancam".into()],
        seed: 11,
        engine: engine.capture(),
        holder: 0x5eed,
        next_expected: Some(9),
        last_sequence: 8,
    };
    let dir = std::env::temp_dir().join(format!("covrank-fuzz-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary directory");
    let path = snapshot::write(&dir, &snap).expect("the snapshot writes");
    let file = std::fs::read(&path).expect("the snapshot reads back");
    std::fs::remove_dir_all(&dir).expect("the temporary directory goes");
    seeds.push(("snapshot", "payload.bin", file[20..].to_vec()));
    seeds.push(("snapshot", "snapshot.bin", file));
    seeds
}

/// The seeds on disk are the ones [`service_decoder_seeds`] makes (`COVRANK_BLESS=1` rewrites
/// them), and each is accepted by its decoder.
#[test]
fn the_service_decoder_seeds_are_current() {
    let bless = std::env::var_os("COVRANK_BLESS").is_some();
    let seeds = service_decoder_seeds();
    for (dir, name, bytes) in &seeds {
        let path = root().join("fuzz/seeds").join(dir).join(name);
        if bless {
            std::fs::create_dir_all(path.parent().expect("a seed directory")).expect("seed directory");
            std::fs::write(&path, bytes).expect("seed written");
        }
        let on_disk = std::fs::read(&path).unwrap_or_default();
        assert!(on_disk == *bytes, "{} is stale: rerun with COVRANK_BLESS=1", path.display());
    }
    use covrank_component::service::edge::{decode_event, decode_grid};
    use covrank_component::service::{journal, snapshot};
    use zerocopy::FromBytes;
    let ctx = bodies::context(&bodies::fuzz_engine());
    for (dir, name, bytes) in &seeds {
        if *dir == "wire_event" {
            let (ev, _) = covrank_ipc_types::ObservationEvent::read_from_prefix(bytes).expect("an event seed");
            assert!(decode_event(&ev, &ctx).is_ok(), "{name} decodes");
        } else if *dir == "wire_grid" {
            let (h, rest) = covrank_ipc_types::GridHeader::read_from_prefix(bytes).expect("a grid seed");
            assert!(decode_grid(&h, &bodies::grid_values(rest), &ctx).is_ok(), "{name} decodes");
        }
    }
    let segment = std::fs::read(root().join("fuzz/seeds/journal/segment.log")).expect("journal seed");
    let (entries, valid) = journal::parse(&segment);
    assert_eq!((entries.len(), valid), (8, segment.len()), "every journal seed record reads back");
    let file = std::fs::read(root().join("fuzz/seeds/snapshot/snapshot.bin")).expect("snapshot seed");
    let snap = snapshot::decode(&file).expect("the snapshot seed decodes");
    assert_eq!(snapshot::decode_payload(&file[20..]).as_ref(), Some(&snap));
    use covrank_component::service::snapshot::DurableEngine;
    assert!(bodies::fuzz_engine().rebuild(&snap.engine, snap.seed).is_ok(), "the snapshot seed rebuilds");
}
