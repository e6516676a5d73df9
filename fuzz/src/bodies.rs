//! The bodies of the fuzz targets: each feeds one parser arbitrary bytes through its in-memory
//! entry point and checks what it returns. A parser may refuse anything; it may not panic, abort
//! or return a grid that breaks its own promises. `fuzz/fuzz_targets/*` run them under libFuzzer;
//! the workspace test `tests/fuzz_corpus.rs` runs them over the seeds on stable.

use covrank_component::engine::grid::Grid;
use covrank_component::engine::scenario::Scenario;
use covrank_component::engine::terrain::geotiff::read_geotiff_bytes;
use covrank_component::engine::terrain::{DemLimits, read_ascii_grid_bytes, read_raw_f32_bytes};

/// A small cell limit, so a claim the parsers accept costs little memory and time per input.
pub const LIMITS: DemLimits = DemLimits { max_cells: 1 << 20 };

/// What every accepted grid promises: within the limit, a usable geometry, no infinite sample
/// (unknown cells are NaN).
fn check_grid(grid: &Grid<f32>) {
    let g = grid.geometry();
    assert!(g.len() <= LIMITS.max_cells && g.len() == grid.data().len());
    assert!(g.cell_size.is_finite() && g.cell_size > 0.0);
    assert!(g.origin_x.is_finite() && g.origin_y.is_finite());
    assert!(grid.data().iter().all(|v| !v.is_infinite()));
}

/// A GeoTIFF file.
pub fn geotiff(data: &[u8]) {
    if let Ok(grid) = read_geotiff_bytes(data, &LIMITS) {
        check_grid(&grid);
    }
}

/// An ESRI ASCII grid file.
pub fn ascii_grid(data: &[u8]) {
    if let Ok(grid) = read_ascii_grid_bytes(data, &LIMITS) {
        check_grid(&grid);
    }
}

/// A raw DEM: the sidecar's JSON, a NUL byte, then the `.f32` data (no NUL: all sidecar).
pub fn raw_sidecar(data: &[u8]) {
    let (sidecar, samples) = match data.iter().position(|&b| b == 0) {
        Some(at) => (&data[..at], &data[at + 1..]),
        None => (data, &[][..]),
    };
    if let Ok(grid) = read_raw_f32_bytes(sidecar, samples, &LIMITS) {
        check_grid(&grid);
        assert_eq!(grid.data().len() * 4, samples.len());
    }
}

/// A scenario file, as TOML and as JSON; an accepted one also has its instruments checked.
pub fn scenario(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    for s in [Scenario::from_toml_str(text), Scenario::from_json_str(text)].into_iter().flatten() {
        let _ = s.instruments();
    }
}
