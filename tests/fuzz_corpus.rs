//! The fuzz targets' bodies (`fuzz/src/bodies.rs`) on stable: each runs over the seeds (the
//! shipped DEMs and scenarios, `fuzz/seeds/`), over the fuzzers' corpus when one is present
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

const TARGETS: [Target; 4] = [
    ("geotiff", bodies::geotiff, &["tests/data", "fuzz/seeds/geotiff"]),
    ("ascii_grid", bodies::ascii_grid, &["fuzz/seeds/ascii"]),
    ("raw_sidecar", bodies::raw_sidecar, &["fuzz/seeds/raw"]),
    ("scenario", bodies::scenario, &["examples/scenarios"]),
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
