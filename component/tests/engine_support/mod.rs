//! Shared builders for the engine's integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use covrank_component::engine::instrument::{Instrument, InstrumentSpec};
use covrank_component::engine::terrain::read_raw_f32;
use covrank_component::engine::{EngineConfig, Grid, GridGeometry, ObservationSpec, Point2};

/// A small navcam-like panorama, a narrow camera with elevation limits, a short-range one.
pub fn instruments() -> Vec<Instrument> {
    let mk = |name: &str, mast: f64, fov: f64, r: [f64; 5], elev: Option<(f64, f64)>| {
        let mut spec = InstrumentSpec::with_paper_profile(name, mast, fov, r);
        spec.min_elevation_deg = elev.map(|e| e.0);
        spec.max_elevation_deg = elev.map(|e| e.1);
        spec.build().expect("valid test instrument")
    };
    vec![
        mk("pano", 1.5, 360.0, [0.6, 3.0, 0.5, 4.5, 0.2], None),
        mk("narrow", 1.2, 60.0, [0.3, 4.0, 0.4, 5.0, 0.3], Some((-40.0, 5.0))),
        mk("short", 0.5, 124.0, [0.2, 1.5, 0.6, 2.0, 0.1], None),
    ]
}

/// Smooth random terrain with optional unknown cells, `rows` x `cols`, 0.5 m cells.
pub fn random_terrain(rows: usize, cols: usize, seed: u64, nan_fraction: f64) -> Grid<f32> {
    let g = GridGeometry::new(rows, cols, 0.5, 0.0, rows as f64 * 0.5).expect("valid");
    let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let bumps: Vec<(f64, f64, f64, f64)> =
        (0..6).map(|_| (next() * rows as f64, next() * cols as f64, 1.5 + 4.0 * next(), 3.0 * next() - 1.0)).collect();
    let mut data = Vec::with_capacity(g.len());
    for r in 0..rows {
        for c in 0..cols {
            let mut z = 0.2 * next();
            for &(br, bc, rad, h) in &bumps {
                let d2 = ((r as f64 - br).powi(2) + (c as f64 - bc).powi(2)) / (rad * rad);
                z += h * (-d2).exp();
            }
            data.push(if next() < nan_fraction { f32::NAN } else { z as f32 });
        }
    }
    Grid::from_vec(g, data).expect("sized")
}

/// The folder of the real test DEMs: `$COVRANK_TEST_DATA`, or the workspace's `tests/data`.
pub fn data_dir() -> PathBuf {
    match std::env::var_os("COVRANK_TEST_DATA") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data"),
    }
}

/// A real DEM from the workspace's `tests/data` (`$COVRANK_TEST_DATA` overrides) reinterpreted at rover scale: `cell` metres per cell, heights
/// scaled by the same factor (visibility is scale-free), cropped to `rows` x `cols`.
pub fn real_terrain(name: &str, cell: f64, rows: usize, cols: usize) -> Grid<f32> {
    let p = data_dir().join(format!("{name}.f32"));
    let dem = read_raw_f32(&p).expect("test DEM reads");
    let scale = cell / dem.geometry().cell_size;
    let (rows, cols) = (rows.min(dem.rows()), cols.min(dem.cols()));
    let g = GridGeometry::new(rows, cols, cell, 0.0, rows as f64 * cell).expect("valid");
    let mut data = Vec::with_capacity(g.len());
    for r in 0..rows {
        for c in 0..cols {
            data.push((dem.at(r, c) as f64 * scale) as f32);
        }
    }
    Grid::from_vec(g, data).expect("sized")
}

/// A spec at map point (x, y).
pub fn spec(id: u32, instrument: u16, x: f64, y: f64, azimuth_deg: f64, cost: f64) -> ObservationSpec {
    ObservationSpec { id, instrument, position: Point2::new(x, y), azimuth_deg, cost }
}

/// Default config.
pub fn config() -> EngineConfig {
    EngineConfig::default()
}
