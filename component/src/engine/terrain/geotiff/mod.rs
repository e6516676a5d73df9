//! GeoTIFF: a float32 DEM reader and float32 / u8 writers.
//!
//! # Reading
//!
//! [`read_geotiff`] accepts single-band float32 GeoTIFFs, striped or tiled, uncompressed, DEFLATE
//! (codes 8 and 32946), LZW or PackBits, with or without a horizontal / floating-point predictor,
//! in either byte order. Decoding is the `tiff` crate's, except tiled LZW, which
//! [`tiled_lzw`] decodes until a `tiff` release fixes its partial-edge-tile bug. Georeferencing
//! comes from `ModelPixelScaleTag` (33550) + `ModelTiepointTag` (33922), or from
//! `ModelTransformationTag` (34264) ([`georef`]). `GDAL_NODATA` (42113) values and non-finite
//! values become NaN ([`nodata`]). When the `GeoKeyDirectoryTag` (34735) says
//! `GTRasterTypeGeoKey` (1025) = 2 (PixelIsPoint), the tie point names a cell centre, so the
//! top-left corner is half a cell further north-west (what GDAL does).
//!
//! Refused, each with a message that names what was found ([`read`] has the checks):
//! * sample formats other than 32-bit IEEE float (uint8, int16, float64, ...);
//! * more than one sample per pixel (multi-band);
//! * other compressions (JPEG, ZSTD, LERC, WebP, LZMA, fax: named with their code);
//! * files whose strips or tiles run past the end of the file (truncated);
//! * images larger than the [`DemLimits`](super::DemLimits) cell limit, or larger than their
//!   compressed data could possibly decode to (the densest DEFLATE, LZW or PackBits stream sets a
//!   bound per byte), and strips or tiles whose decoded size exceeds the limit: all checked
//!   before any allocation, and the sample buffer is reserved fallibly, so a hostile header is an
//!   error, never an abort;
//! * non-square pixels, rotated or sheared transforms, rows that run south to north;
//! * geographic (latitude / longitude) models, and projected or vertical units other than metres
//!   (`ProjLinearUnitsGeoKey`, `VerticalUnitsGeoKey`), since the engine measures in metres. Units
//!   implied only by an EPSG CRS code are not looked up (there is no CRS database here);
//! * **no georeferencing at all.** A DEM without a cell size cannot be placed in metres, and a
//!   guessed cell size of 1 would silently scale every instrument range, so the reader refuses
//!   rather than guess. Add the tags (`gdal_edit.py -a_ullr ...`, or `gdal_translate -a_ullr`), or
//!   use a raw `.f32` with a `.json` sidecar.
//!
//! Only the first image (IFD) is read: later ones are overviews or masks in GDAL's files.
//! [`read_geotiff_with_crs`] also returns the file's coordinate reference system as its GeoKey
//! tags hold it ([`GeoTiffCrs`]), so outputs can carry it on.
//!
//! # Writing
//!
//! [`write_geotiff_f32`] and [`write_geotiff_u8`] write one striped band, DEFLATE-compressed by
//! default ([`GeoTiffCompression`]), with `ModelPixelScaleTag` and `ModelTiepointTag` (PixelIsArea)
//! so GDAL and QGIS place them, and the CRS given in [`WriteOptions`] (none by default: the map
//! frame is local). The float32 writer adds `GDAL_NODATA = "nan"` so NaN cells read back as
//! nodata; the u8 writer tags the nodata value it is given. Files are encoded in memory and
//! written in one call, so an encoding error never leaves a half-written file behind
//! ([`write`](mod@write)).

pub mod georef;
pub mod nodata;
pub mod read;
pub mod tiled_lzw;
pub mod write;

#[cfg(test)]
mod fixtures;
#[cfg(test)]
mod tests;

pub use georef::GeoTiffCrs;
pub use read::{read_geotiff, read_geotiff_bytes, read_geotiff_with, read_geotiff_with_crs};
pub use write::{
    GeoTiffCompression, WriteOptions, write_geotiff_f32, write_geotiff_f32_opts, write_geotiff_f32_with,
    write_geotiff_u8, write_geotiff_u8_opts, write_geotiff_u8_with,
};

/// `ModelPixelScaleTag`: (sx, sy, sz).
const TAG_PIXEL_SCALE: u16 = 33550;
/// `ModelTiepointTag`: (i, j, k, x, y, z) per tie point.
const TAG_TIEPOINT: u16 = 33922;
/// `ModelTransformationTag`: a row-major 4 x 4 matrix.
const TAG_TRANSFORMATION: u16 = 34264;
/// `GeoKeyDirectoryTag`.
const TAG_GEOKEYS: u16 = 34735;
/// `GeoDoubleParamsTag`: the double-valued GeoKeys.
const TAG_GEO_DOUBLES: u16 = 34736;
/// `GeoAsciiParamsTag`: the text-valued GeoKeys ('|'-terminated), e.g. citations.
const TAG_GEO_ASCII: u16 = 34737;
/// `GDAL_NODATA`: the nodata value as ASCII.
const TAG_GDAL_NODATA: u16 = 42113;

/// `GTModelTypeGeoKey`: 1 projected, 2 geographic, 3 geocentric.
const KEY_MODEL_TYPE: u16 = 1024;
/// `GTRasterTypeGeoKey`: 1 PixelIsArea, 2 PixelIsPoint.
const KEY_RASTER_TYPE: u16 = 1025;
/// `ProjectedCSTypeGeoKey`: the EPSG code of a projected CRS.
const KEY_PROJECTED_CRS: u16 = 3072;
/// `ProjLinearUnitsGeoKey`: 9001 is the metre.
const KEY_PROJ_LINEAR_UNITS: u16 = 3076;
/// `VerticalUnitsGeoKey`: units of the heights.
const KEY_VERTICAL_UNITS: u16 = 4099;
/// EPSG unit code of the metre.
const UNIT_METRE: u16 = 9001;

/// TIFF compression code of LZW.
const COMPRESSION_LZW: u16 = 5;
