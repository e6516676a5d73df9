//! Terrain: DEM readers, the height frame, downsampling and the synthetic generator.
//!
//! Every reader returns a [`Grid<f32>`] in the map frame of [`crate::engine::grid`] with NaN for
//! unknown cells (nodata). Readers check everything they are given and fail with a
//! [`TerrainError`] naming the problem; nothing is half-read.

use std::path::{Path, PathBuf};

use super::grid::{Grid, GridError};

pub mod raw;

pub use raw::read_raw_f32;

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
