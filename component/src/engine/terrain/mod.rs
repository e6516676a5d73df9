//! Terrain: DEM readers, the height frame, downsampling and the synthetic generator.
//!
//! Every reader returns a [`Grid<f32>`] in the map frame of [`crate::engine::grid`] with NaN for
//! unknown cells (nodata). Readers check everything they are given and fail with a
//! [`TerrainError`] naming the problem; nothing is half-read.
//!
//! * [`load_dem`]: a DEM file chosen by extension: `.tif` / `.tiff` ([`geotiff`]), `.asc`
//!   ([`ascii`]), `.f32` with a `.json` sidecar ([`raw`]).
//! * [`open`]: what a scenario's `terrain.dem` names: such a path (relative to the scenario's
//!   directory) or a built-in synthetic site (`"synthetic:craters?seed=7&size=512&cell=0.5"`,
//!   [`synthetic`]).
//! * [`downsample`]: the paper's resolution knob k (block means of known cells).
//! * [`HeightFrame`]: z-up or z-down heights.
//! * [`shrink_lengths`]: the same terrain at another scale (visibility is scale-free).

use std::path::{Path, PathBuf};

use super::grid::{Grid, GridError};

pub mod ascii;
pub mod curvature;
mod downsample;
pub mod geotiff;
pub mod raw;
pub mod synthetic;

pub use ascii::{read_ascii_grid, read_ascii_grid_bytes};
pub use curvature::{Body, Curvature};
pub use downsample::downsample;
pub use geotiff::{GeoTiffCrs, read_geotiff, write_geotiff_f32, write_geotiff_u8};
pub use raw::{read_raw_f32, read_raw_f32_bytes};
pub use synthetic::SyntheticSite;

/// Prefix of a synthetic terrain spec in [`open`].
pub const SYNTHETIC_PREFIX: &str = "synthetic:";

/// Reads a DEM file, choosing the reader by extension (case-insensitive): `.tif` / `.tiff`
/// GeoTIFF float32, `.asc` ESRI ASCII grid, `.f32` raw with a `.json` sidecar. The size is
/// bounded by the default [`DemLimits`].
pub fn load_dem(path: &Path) -> Result<Grid<f32>, TerrainError> {
    load_dem_with_crs(path).map(|(grid, _)| grid)
}

/// [`load_dem`], also returning the DEM's coordinate reference system: a GeoTIFF's GeoKeys, and
/// none ([`GeoTiffCrs::default`]) for the formats that carry no CRS.
pub fn load_dem_with_crs(path: &Path) -> Result<(Grid<f32>, GeoTiffCrs), TerrainError> {
    let limits = DemLimits::default();
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("tif" | "tiff") => geotiff::read_geotiff_with_crs(path, &limits),
        Some("asc") => ascii::read_ascii_grid_with(path, &limits).map(|g| (g, GeoTiffCrs::default())),
        Some("f32") => raw::read_raw_f32_with(path, &limits).map(|g| (g, GeoTiffCrs::default())),
        _ => Err(TerrainError::UnsupportedFormat(path.to_path_buf())),
    }
}

/// How large a DEM the readers accept. Every reader checks the size a header claims against
/// [`DemLimits::max_cells`] and against what the file can hold (its length, or for compressed
/// data the most that many bytes can decode to) before it allocates, and allocates fallibly, so
/// a hostile header is a [`TerrainError`], never an aborted process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DemLimits {
    /// The largest rows x cols accepted (at most [`MAX_CELLS`](super::grid::MAX_CELLS)).
    pub max_cells: usize,
}

impl DemLimits {
    /// The default cell limit: 2^28 cells (16 384 x 16 384, 1 GiB of float32 samples).
    pub const DEFAULT_MAX_CELLS: usize = 1 << 28;

    /// Refuses a `rows` x `cols` claim above the limit; returns the cell count.
    pub(crate) fn check(&self, origin: &Path, rows: usize, cols: usize) -> Result<usize, TerrainError> {
        let max = self.max_cells.min(super::grid::MAX_CELLS);
        match rows.checked_mul(cols) {
            Some(n) if n <= max => Ok(n),
            _ => Err(TerrainError::format(
                origin,
                format!("claims {rows} x {cols} cells, more than the limit of {max} cells a DEM may have"),
            )),
        }
    }
}

impl Default for DemLimits {
    fn default() -> Self {
        Self { max_cells: Self::DEFAULT_MAX_CELLS }
    }
}

/// A vector of `n` copies of `fill`, reserved fallibly: an allocation the system refuses is a
/// [`TerrainError`] naming the size, not an abort.
pub(crate) fn try_filled<T: Clone>(origin: &Path, n: usize, fill: T) -> Result<Vec<T>, TerrainError> {
    let mut v = try_with_capacity(origin, n)?;
    v.resize(n, fill);
    Ok(v)
}

/// An empty vector with room for `n` elements, reserved fallibly (see [`try_filled`]).
pub(crate) fn try_with_capacity<T>(origin: &Path, n: usize) -> Result<Vec<T>, TerrainError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| {
        TerrainError::format(
            origin,
            format!("cannot allocate {n} samples ({} bytes) for the grid", n.saturating_mul(size_of::<T>())),
        )
    })?;
    Ok(v)
}

/// Opens the terrain a scenario names: a synthetic spec (starting with `synthetic:`, see
/// [`SyntheticSite::parse`]) or a DEM path for [`load_dem`], relative to `base_dir` unless absolute.
pub fn open(dem: &str, base_dir: &Path) -> Result<Grid<f32>, TerrainError> {
    if dem.starts_with(SYNTHETIC_PREFIX) {
        let site = SyntheticSite::parse(dem)?;
        tracing::info!(spec = %site, "generating synthetic terrain");
        return Ok(site.generate());
    }
    if dem.trim().is_empty() {
        return Err(TerrainError::Parameter("the DEM path is empty".into()));
    }
    load_dem(&base_dir.join(dem))
}

/// `t` with every length divided by `factor`: cell size, origin and heights. Lines of sight
/// between scaled points are the scaled lines of sight, so this is the same terrain at another
/// scale; a fixed mast sees it differently (180 turns a 90 m DEM into a rover's 0.5 m cells).
/// A `factor` that is not positive and finite gives an unusable cell size (an error).
pub fn shrink_lengths(t: &Grid<f32>, factor: f64) -> Result<Grid<f32>, GridError> {
    let g = t.geometry();
    let geometry =
        super::grid::GridGeometry::new(g.rows, g.cols, g.cell_size / factor, g.origin_x / factor, g.origin_y / factor)?;
    Grid::from_vec(geometry, t.data().iter().map(|&z| (f64::from(z) / factor) as f32).collect())
}

/// How a DEM's heights are signed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeightFrame {
    /// Heights grow upwards (the map frame's z).
    #[default]
    ZUp,
    /// Heights grow downwards (e.g. JPL SITE frame, north-east-down): negated on load.
    ZDown,
}

impl HeightFrame {
    /// Converts a grid of heights in this frame into the map frame (z up), in place.
    pub fn to_z_up(self, grid: &mut Grid<f32>) {
        if self == HeightFrame::ZDown {
            for v in grid.data_mut() {
                *v = -*v;
            }
        }
    }
}

/// Errors of terrain input; each names the file and the problem.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TerrainError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// the file
        path: PathBuf,
        /// why
        source: std::io::Error,
    },
    /// The file's content is not what its format requires.
    #[error("{path}: {reason}")]
    Format {
        /// the file
        path: PathBuf,
        /// what is wrong, specifically
        reason: String,
    },
    /// The described grid is not usable.
    #[error("{path}: {source}")]
    Grid {
        /// the file
        path: PathBuf,
        /// the geometry problem
        source: GridError,
    },
    /// The extension does not name a supported DEM format.
    #[error(
        "{0}: unsupported DEM format (expected .tif/.tiff GeoTIFF, .asc ESRI ASCII grid or .f32 with a .json sidecar)"
    )]
    UnsupportedFormat(PathBuf),
    /// A bad parameter (downsampling factor, synthetic spec, ...).
    #[error("{0}")]
    Parameter(String),
}

impl TerrainError {
    pub(crate) fn format(path: &Path, reason: impl Into<String>) -> Self {
        TerrainError::Format { path: path.to_path_buf(), reason: reason.into() }
    }
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        TerrainError::Io { path: path.to_path_buf(), source }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data_dir() -> PathBuf {
        crate::test_data::dir()
    }

    #[test]
    fn load_dem_chooses_the_reader_by_extension() {
        let tif = load_dem(&data_dir().join("volcano_maungawhau_10m.tif")).expect("tif reads");
        let raw = load_dem(&data_dir().join("volcano_maungawhau_10m.f32")).expect("f32 reads");
        assert_eq!(tif.geometry(), raw.geometry());
        let err = load_dem(&data_dir().join("volcano_maungawhau_10m.json")).expect_err("json is no DEM");
        assert!(matches!(err, TerrainError::UnsupportedFormat(_)), "{err}");
        let err = load_dem(Path::new("no_extension")).expect_err("no extension");
        assert!(matches!(err, TerrainError::UnsupportedFormat(_)), "{err}");
    }

    #[test]
    fn open_resolves_paths_against_the_base_dir_and_builds_synthetic_sites() {
        let g = open("volcano_maungawhau_10m.TIF", &data_dir());
        // the extension match is case-insensitive, but the file system is not
        assert!(matches!(g, Err(TerrainError::Io { .. })), "{g:?}");
        let g = open("volcano_maungawhau_10m.tif", &data_dir()).expect("relative path");
        assert_eq!((g.rows(), g.cols()), (87, 61));
        let abs = data_dir().join("bci_bei_elev_5m.tif");
        let abs = abs.to_str().expect("utf-8 path");
        let g = open(abs, Path::new("/nonexistent")).expect("absolute path ignores base_dir");
        assert_eq!((g.rows(), g.cols()), (101, 201));
        let s = open("synthetic:craters?seed=3&size=64&cell=0.5", Path::new("/nonexistent")).expect("synthetic");
        assert_eq!((s.rows(), s.cols(), s.geometry().cell_size), (64, 64, 0.5));
        assert!(matches!(open("synthetic:craters?sede=3", &data_dir()), Err(TerrainError::Parameter(_))));
        assert!(matches!(open("  ", &data_dir()), Err(TerrainError::Parameter(_))));
    }

    #[test]
    fn z_down_heights_are_negated() {
        let geo = crate::engine::grid::GridGeometry::new(1, 2, 1.0, 0.0, 1.0).expect("geometry");
        let mut g = Grid::from_vec(geo, vec![1.5, f32::NAN]).expect("grid");
        HeightFrame::ZDown.to_z_up(&mut g);
        assert_eq!(g.at(0, 0), -1.5);
        assert!(g.at(0, 1).is_nan());
        HeightFrame::ZUp.to_z_up(&mut g);
        assert_eq!(g.at(0, 0), -1.5);
    }

    #[test]
    fn shrinking_lengths_scales_cells_origin_and_heights() {
        let g = crate::engine::grid::GridGeometry::new(2, 3, 90.0, -900.0, 1800.0).expect("geometry");
        let t = Grid::from_vec(g, vec![180.0, 90.0, f32::NAN, 0.0, -45.0, 360.0]).expect("grid");
        let s = shrink_lengths(&t, 180.0).expect("valid factor");
        let h = s.geometry();
        assert_eq!((h.rows, h.cols, h.cell_size, h.origin_x, h.origin_y), (2, 3, 0.5, -5.0, 10.0));
        assert_eq!(&s.data()[..2], &[1.0, 0.5]);
        assert!(s.data()[2].is_nan());
        assert_eq!(&s.data()[3..], &[0.0, -0.25, 2.0]);
        assert!(shrink_lengths(&t, 0.0).is_err());
        assert!(shrink_lengths(&t, f64::NAN).is_err());
    }
}
