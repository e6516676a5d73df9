//! Hostile DEM files through the CLI, under a 4 GiB address-space limit (`ulimit -v 4194304`):
//! a few hundred bytes claiming 46 000 x 46 000 cells (8.5 GB of samples) in each format is one
//! clear error and exit code 1 from `covrank viewshed` and `covrank rank`, never an abort.

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::TempDir;

/// `covrank args...` under `ulimit -v 4194304` (KiB: 4 GiB of address space).
fn covrank_limited(args: &[&str]) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 4194304 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_covrank"))
        .args(args)
        .output()
        .expect("sh runs")
}

/// A little-endian float32 TIFF of `width` x `height` samples in one uncompressed 4-byte strip,
/// georeferenced (pixel scale + tie point): what a truncated or forged header looks like.
fn forged_geotiff(width: u32, height: u32) -> Vec<u8> {
    // header | 4 data bytes | scale (3 doubles) | tie point (6 doubles) | IFD
    let mut out = b"II*\0".to_vec();
    out.extend_from_slice(&[0; 4]);
    let data_at = out.len() as u32;
    out.extend_from_slice(&[0; 4]);
    let scale_at = out.len() as u32;
    for v in [1.0f64, 1.0, 0.0] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    let tie_at = out.len() as u32;
    for v in [0.0f64, 0.0, 0.0, 0.0, f64::from(height), 0.0] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    let ifd = out.len() as u32;
    out[4..8].copy_from_slice(&ifd.to_le_bytes());
    // (tag, type, count, value): SHORT 3, LONG 4, DOUBLE 12 (value = offset)
    let entries: [(u16, u16, u32, u32); 13] = [
        (256, 4, 1, width),
        (257, 4, 1, height),
        (258, 3, 1, 32),
        (259, 3, 1, 1),
        (262, 3, 1, 1),
        (273, 4, 1, data_at),
        (277, 3, 1, 1),
        (278, 4, 1, height),
        (279, 4, 1, 4),
        (339, 3, 1, 3),
        (33550, 12, 3, scale_at),
        (33922, 12, 6, tie_at),
        (42113, 2, 4, u32::from_le_bytes(*b"nan\0")),
    ];
    out.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    for (tag, ty, count, value) in entries {
        out.extend_from_slice(&tag.to_le_bytes());
        out.extend_from_slice(&ty.to_le_bytes());
        out.extend_from_slice(&count.to_le_bytes());
        out.extend_from_slice(&value.to_le_bytes());
    }
    out.extend_from_slice(&[0; 4]);
    out
}

/// Writes the three hostile DEMs into `dir`: (file name, what the message must say).
fn hostile_dems(dir: &TempDir) -> Vec<(&'static str, &'static str)> {
    let tif = forged_geotiff(46_000, 46_000);
    assert!(tif.len() < 300, "the forged GeoTIFF is {} bytes", tif.len());
    std::fs::write(dir.join("huge.tif"), tif).expect("write");
    std::fs::write(dir.join("huge.asc"), "ncols 46000\nnrows 46000\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n")
        .expect("write");
    std::fs::write(dir.join("huge.f32"), [0u8; 16]).expect("write");
    std::fs::write(
        dir.join("huge.json"),
        r#"{"rows": 46000, "cols": 46000, "cell_size": 1.0, "x_origin_top_left_corner": 0.0, "y_origin_top_left_corner": 46000.0}"#,
    )
    .expect("write");
    let claim = "claims 46000 x 46000 cells, more than the limit of 268435456 cells a DEM may have";
    vec![("huge.tif", claim), ("huge.asc", claim), ("huge.f32", claim)]
}

/// Exit code 1, the claim named exactly once, no panic or allocation failure.
fn assert_refused(out: &Output, needle: &str, what: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{what}: status {:?}, stderr:\n{stderr}", out.status);
    assert_eq!(stderr.matches(needle).count(), 1, "{what}: expected {needle:?} once in:\n{stderr}");
    for bad in ["panicked", "memory allocation", "Aborted", "SIGABRT"] {
        assert!(!stderr.contains(bad), "{what}: {bad:?} in:\n{stderr}");
    }
}

#[test]
fn viewshed_refuses_dems_claiming_more_cells_than_allowed_under_a_4_gib_limit() {
    let dir = TempDir::new("hostile-dem-viewshed");
    for (name, needle) in hostile_dems(&dir) {
        let dem = dir.join(name);
        let out_tif = dir.join("vs.tif");
        let args = ["viewshed", "--dem", path(&dem), "--x", "10", "--y", "10", "--out", path(&out_tif)];
        let out = covrank_limited(&args);
        assert_refused(&out, needle, name);
        assert!(!out_tif.exists(), "{name}: nothing is written");
    }
}

#[test]
fn rank_refuses_scenarios_on_dems_claiming_more_cells_than_allowed_under_a_4_gib_limit() {
    let dir = TempDir::new("hostile-dem-rank");
    for (name, needle) in hostile_dems(&dir) {
        let scenario = dir.join("s.toml");
        std::fs::write(&scenario, format!("[terrain]\ndem = {name:?}\n")).expect("write");
        let out = covrank_limited(&["rank", "--scenario", path(&scenario)]);
        assert_refused(&out, needle, name);
    }
}

fn path(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}
