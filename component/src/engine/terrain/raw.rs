//! Raw row-major little-endian `.f32` elevations with a `.json` sidecar.
//!
//! The sidecar (same stem, `.json`) gives `rows`, `cols`, the cell size (`cell_size`, or
//! `cell_size_x` = `cell_size_y`) and the top-left corner (`x_origin_top_left_corner`,
//! `y_origin_top_left_corner`, or `origin_x` / `origin_y`); optional `nodata`. This is the layout
//! of the DEMs in `tests/data/`. Unknown keys are allowed (those files carry provenance).

use std::io::Read;
use std::path::Path;

use super::{DemLimits, TerrainError, try_with_capacity};
use crate::engine::grid::{Grid, GridGeometry};

#[derive(Debug, serde::Deserialize)]
struct Sidecar {
    rows: usize,
    cols: usize,
    cell_size: Option<f64>,
    cell_size_x: Option<f64>,
    cell_size_y: Option<f64>,
    #[serde(alias = "origin_x")]
    x_origin_top_left_corner: Option<f64>,
    #[serde(alias = "origin_y")]
    y_origin_top_left_corner: Option<f64>,
    nodata: Option<f64>,
    dtype: Option<String>,
    byte_order: Option<String>,
}

/// Reads `path` (`.f32`) and its sidecar `path.with_extension("json")`, within the default
/// [`DemLimits`].
pub fn read_raw_f32(path: &Path) -> Result<Grid<f32>, TerrainError> {
    read_raw_f32_with(path, &DemLimits::default())
}

/// [`read_raw_f32`] within the given limits: the sidecar's size claim is checked against them
/// and against the data file's length before the data is read.
pub fn read_raw_f32_with(path: &Path, limits: &DemLimits) -> Result<Grid<f32>, TerrainError> {
    let sidecar_path = path.with_extension("json");
    let text = std::fs::read(&sidecar_path).map_err(|e| TerrainError::io(&sidecar_path, e))?;
    let (geometry, nodata) = parse_sidecar(&sidecar_path, &text, limits)?;
    let file = std::fs::File::open(path).map_err(|e| TerrainError::io(path, e))?;
    let len = file.metadata().map_err(|e| TerrainError::io(path, e))?.len();
    check_length(path, &geometry, len)?;
    let mut bytes = try_with_capacity(path, len as usize)?;
    file.take(len).read_to_end(&mut bytes).map_err(|e| TerrainError::io(path, e))?;
    samples(path, geometry, nodata, &bytes)
}

/// A raw DEM held in memory: the sidecar's JSON and the data bytes (what [`read_raw_f32_with`]
/// reads from the two files); errors name the files `<memory>.json` and `<memory>`.
pub fn read_raw_f32_bytes(sidecar: &[u8], data: &[u8], limits: &DemLimits) -> Result<Grid<f32>, TerrainError> {
    let (geometry, nodata) = parse_sidecar(Path::new("<memory>.json"), sidecar, limits)?;
    let origin = Path::new("<memory>");
    check_length(origin, &geometry, data.len() as u64)?;
    samples(origin, geometry, nodata, data)
}

/// The grid and nodata value the sidecar describes, within `limits`.
fn parse_sidecar(
    sidecar_path: &Path,
    text: &[u8],
    limits: &DemLimits,
) -> Result<(GridGeometry, Option<f32>), TerrainError> {
    let sc: Sidecar = serde_json::from_slice(text)
        .map_err(|e| TerrainError::format(sidecar_path, format!("sidecar is not valid: {e}")))?;
    if let Some(d) = &sc.dtype
        && d != "float32"
    {
        return Err(TerrainError::format(sidecar_path, format!("dtype is {d:?}, only \"float32\" is supported")));
    }
    if let Some(b) = &sc.byte_order
        && b != "little"
    {
        return Err(TerrainError::format(sidecar_path, format!("byte_order is {b:?}, only \"little\" is supported")));
    }
    let cell = match (sc.cell_size, sc.cell_size_x, sc.cell_size_y) {
        (Some(s), _, _) => s,
        (None, Some(x), Some(y)) if x == y => x,
        (None, Some(x), Some(y)) => {
            return Err(TerrainError::format(
                sidecar_path,
                format!("cells are not square ({x} x {y}); resample the DEM first"),
            ));
        }
        (None, Some(x), None) | (None, None, Some(x)) => x,
        (None, None, None) => {
            return Err(TerrainError::format(sidecar_path, "no cell_size (or cell_size_x / cell_size_y)"));
        }
    };
    let (Some(x0), Some(y0)) = (sc.x_origin_top_left_corner, sc.y_origin_top_left_corner) else {
        return Err(TerrainError::format(
            sidecar_path,
            "no top-left origin (x_origin_top_left_corner / y_origin_top_left_corner)",
        ));
    };
    limits.check(sidecar_path, sc.rows, sc.cols)?;
    let geometry = GridGeometry::new(sc.rows, sc.cols, cell, x0, y0)
        .map_err(|e| TerrainError::Grid { path: sidecar_path.to_path_buf(), source: e })?;
    Ok((geometry, sc.nodata.map(|v| v as f32)))
}

/// The data holds exactly the sidecar's float32 samples.
fn check_length(path: &Path, geometry: &GridGeometry, len: u64) -> Result<(), TerrainError> {
    let expected = geometry.len() as u64 * 4;
    if len != expected {
        return Err(TerrainError::format(
            path,
            format!(
                "holds {len} bytes but the sidecar's {} x {} float32 grid needs {expected}",
                geometry.rows, geometry.cols
            ),
        ));
    }
    Ok(())
}

/// The samples of `bytes` (already of the right length), nodata and non-finite values as NaN.
fn samples(path: &Path, geometry: GridGeometry, nodata: Option<f32>, bytes: &[u8]) -> Result<Grid<f32>, TerrainError> {
    let mut data = try_with_capacity(path, geometry.len())?;
    data.extend(bytes.chunks_exact(4).map(|b| {
        let v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        if Some(v) == nodata || !v.is_finite() { f32::NAN } else { v }
    }));
    Grid::from_vec(geometry, data).map_err(|e| TerrainError::Grid { path: path.to_path_buf(), source: e })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_shared_volcano() {
        let p = crate::test_data::dir().join("volcano_maungawhau_10m.f32");
        let g = read_raw_f32(&p).expect("volcano reads");
        assert_eq!((g.rows(), g.cols()), (87, 61));
        assert_eq!(g.geometry().cell_size, 10.0);
        assert_eq!((g.geometry().origin_x, g.geometry().origin_y), (0.0, 870.0));
        let max = g.data().iter().cloned().fold(f32::MIN, f32::max);
        assert_eq!(max, 195.0);
    }

    #[test]
    fn sidecar_origins_are_read_exactly() {
        // needs serde_json's float_roundtrip: its default parser is off by one ulp here
        let p = crate::test_data::dir().join("jacksboro_tm_90m_330x330.f32");
        let g = read_raw_f32(&p).expect("jacksboro reads");
        assert_eq!(g.geometry().origin_x, -14877.224834043453);
        assert_eq!(g.geometry().origin_y.to_bits(), 15017.187665411559f64.to_bits());
    }

    #[test]
    fn a_sidecar_that_does_not_match_the_data_is_refused() {
        let dir = std::env::temp_dir().join(format!("covrank-raw-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let p = dir.join("short.f32");
        std::fs::write(&p, [0u8; 12]).expect("write");
        std::fs::write(
            p.with_extension("json"),
            r#"{"rows": 2, "cols": 2, "cell_size": 1.0, "x_origin_top_left_corner": 0.0, "y_origin_top_left_corner": 2.0}"#,
        )
        .expect("write");
        let err = read_raw_f32(&p).expect_err("12 bytes is not 2 x 2 floats");
        assert!(err.to_string().contains("holds 12 bytes"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn size_claims_beyond_the_limit_or_the_data_are_refused_before_reading() {
        let limits = DemLimits::default();
        let sidecar = |rows: usize, cols: usize| {
            format!(
                r#"{{"rows": {rows}, "cols": {cols}, "cell_size": 1.0, "x_origin_top_left_corner": 0.0, "y_origin_top_left_corner": 2.0}}"#
            )
        };
        let err = read_raw_f32_bytes(sidecar(46_000, 46_000).as_bytes(), &[0; 12], &limits).expect_err("46 000^2");
        assert!(err.to_string().contains("<memory>.json: claims 46000 x 46000 cells, more than the limit"), "{err}");
        let err = read_raw_f32_bytes(sidecar(10_000, 10_000).as_bytes(), &[0; 12], &limits).expect_err("short");
        assert!(err.to_string().contains("<memory>: holds 12 bytes but the sidecar's 10000 x 10000"), "{err}");
        let g = read_raw_f32_bytes(sidecar(1, 2).as_bytes(), &[0, 0, 128, 63, 0, 0, 0, 64], &limits).expect("1 x 2");
        assert_eq!(g.data(), &[1.0, 2.0]);
        let err = read_raw_f32_bytes(b"{", &[], &limits).expect_err("bad json");
        assert!(err.to_string().contains("sidecar is not valid"), "{err}");
        // the file path checks the length from the metadata, before reading the data
        let dir = std::env::temp_dir().join(format!("covrank-raw-limits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let p = dir.join("huge.f32");
        std::fs::write(&p, [0u8; 12]).expect("write");
        std::fs::write(p.with_extension("json"), sidecar(46_000, 46_000)).expect("write");
        let err = read_raw_f32(&p).expect_err("46 000^2");
        assert!(err.to_string().contains("claims 46000 x 46000 cells"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
