//! Writers: one striped band (float32 or u8), placed by pixel scale and tie point (PixelIsArea),
//! with the CRS and nodata they are given; encoded in memory and written in one call.

use std::io::Cursor;
use std::path::Path;

use tiff::encoder::{Compression, DeflateLevel, TiffEncoder, colortype};
use tiff::tags::Tag;

use super::georef::GeoTiffCrs;
use super::nodata::nodata_text;
use super::{TAG_GDAL_NODATA, TAG_GEO_ASCII, TAG_GEO_DOUBLES, TAG_GEOKEYS, TAG_PIXEL_SCALE, TAG_TIEPOINT};
use crate::engine::grid::{Grid, GridGeometry};
use crate::engine::terrain::TerrainError;

/// How [`write_geotiff_f32_with`] and [`write_geotiff_u8_with`] compress the strips.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GeoTiffCompression {
    /// No compression: the most widely readable layout.
    None,
    /// DEFLATE (TIFF compression 8), default level: read by GDAL, QGIS and libtiff.
    #[default]
    Deflate,
}

/// What a writer adds to the samples: the compression and the coordinate reference system.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WriteOptions {
    /// how the strips are compressed
    pub compression: GeoTiffCompression,
    /// the CRS written as GeoKeys (empty: none, a local map frame)
    pub crs: GeoTiffCrs,
}

/// Writes a float32 GeoTIFF (DEFLATE) that [`read_geotiff`](super::read_geotiff), GDAL and QGIS
/// read back in place; NaN cells are marked nodata.
pub fn write_geotiff_f32(path: &Path, grid: &Grid<f32>) -> Result<(), TerrainError> {
    write_geotiff_f32_with(path, grid, GeoTiffCompression::default())
}

/// [`write_geotiff_f32`] with a choice of compression.
pub fn write_geotiff_f32_with(
    path: &Path,
    grid: &Grid<f32>,
    compression: GeoTiffCompression,
) -> Result<(), TerrainError> {
    write_geotiff_f32_opts(path, grid, &WriteOptions { compression, ..WriteOptions::default() })
}

/// [`write_geotiff_f32`] with a choice of compression and CRS.
pub fn write_geotiff_f32_opts(path: &Path, grid: &Grid<f32>, options: &WriteOptions) -> Result<(), TerrainError> {
    let bytes = encode(path, grid.geometry(), options.compression, |enc, w, h| {
        let mut image = enc.new_image::<colortype::Gray32Float>(w, h)?;
        write_georef_tags(image.encoder(), grid.geometry(), &options.crs)?;
        image.encoder().write_tag(Tag::Unknown(TAG_GDAL_NODATA), nodata_text(f64::NAN).as_str())?;
        image.write_data(grid.data())
    })?;
    std::fs::write(path, bytes).map_err(|e| TerrainError::io(path, e))
}

/// Writes a u8 GeoTIFF (DEFLATE) of `values` (row-major, `geometry.len()` of them), e.g. a
/// viewshed (0 hidden, 1 visible, 2 beyond range).
pub fn write_geotiff_u8(path: &Path, geometry: &GridGeometry, values: &[u8]) -> Result<(), TerrainError> {
    write_geotiff_u8_with(path, geometry, values, GeoTiffCompression::default())
}

/// [`write_geotiff_u8`] with a choice of compression.
pub fn write_geotiff_u8_with(
    path: &Path,
    geometry: &GridGeometry,
    values: &[u8],
    compression: GeoTiffCompression,
) -> Result<(), TerrainError> {
    write_geotiff_u8_opts(path, geometry, values, None, &WriteOptions { compression, ..WriteOptions::default() })
}

/// [`write_geotiff_u8`] with a nodata value (tagged `GDAL_NODATA`), a compression and a CRS.
pub fn write_geotiff_u8_opts(
    path: &Path,
    geometry: &GridGeometry,
    values: &[u8],
    nodata: Option<u8>,
    options: &WriteOptions,
) -> Result<(), TerrainError> {
    if values.len() != geometry.len() {
        return Err(TerrainError::Parameter(format!(
            "{}: {} values given for a {} x {} grid ({} cells)",
            path.display(),
            values.len(),
            geometry.rows,
            geometry.cols,
            geometry.len()
        )));
    }
    let bytes = encode(path, geometry, options.compression, |enc, w, h| {
        let mut image = enc.new_image::<colortype::Gray8>(w, h)?;
        write_georef_tags(image.encoder(), geometry, &options.crs)?;
        if let Some(v) = nodata {
            image.encoder().write_tag(Tag::Unknown(TAG_GDAL_NODATA), nodata_text(f64::from(v)).as_str())?;
        }
        image.write_data(values)
    })?;
    std::fs::write(path, bytes).map_err(|e| TerrainError::io(path, e))
}

type MemEncoder<'a> = TiffEncoder<&'a mut Cursor<Vec<u8>>>;

/// Encodes into memory with `body`, which writes the image with the given width and height.
fn encode(
    path: &Path,
    geometry: &GridGeometry,
    compression: GeoTiffCompression,
    body: impl FnOnce(&mut MemEncoder<'_>, u32, u32) -> tiff::TiffResult<()>,
) -> Result<Vec<u8>, TerrainError> {
    let (Ok(w), Ok(h)) = (u32::try_from(geometry.cols), u32::try_from(geometry.rows)) else {
        return Err(TerrainError::Parameter(format!(
            "{}: a {} x {} grid is too large for a TIFF",
            path.display(),
            geometry.rows,
            geometry.cols
        )));
    };
    let compression = match compression {
        GeoTiffCompression::None => Compression::Uncompressed,
        GeoTiffCompression::Deflate => Compression::Deflate(DeflateLevel::default()),
    };
    let mut cursor = Cursor::new(Vec::new());
    let fail = |e: tiff::TiffError| TerrainError::format(path, format!("cannot encode the GeoTIFF: {e}"));
    {
        let mut enc = TiffEncoder::new(&mut cursor).map_err(fail)?.with_compression(compression);
        body(&mut enc, w, h).map_err(fail)?;
    }
    Ok(cursor.into_inner())
}

/// ModelPixelScale + ModelTiepoint (PixelIsArea: cell (0, 0)'s top-left corner), and the CRS's
/// GeoKeys when it has any.
fn write_georef_tags<W: std::io::Write + std::io::Seek, K: tiff::encoder::TiffKind>(
    enc: &mut tiff::encoder::DirectoryEncoder<'_, W, K>,
    g: &GridGeometry,
    crs: &GeoTiffCrs,
) -> tiff::TiffResult<()> {
    enc.write_tag(Tag::Unknown(TAG_PIXEL_SCALE), &[g.cell_size, g.cell_size, 0.0][..])?;
    enc.write_tag(Tag::Unknown(TAG_TIEPOINT), &[0.0, 0.0, 0.0, g.origin_x, g.origin_y, 0.0][..])?;
    if let Some((keys, doubles, ascii)) = crs.tags() {
        enc.write_tag(Tag::Unknown(TAG_GEOKEYS), &keys[..])?;
        if !doubles.is_empty() {
            enc.write_tag(Tag::Unknown(TAG_GEO_DOUBLES), doubles)?;
        }
        if !ascii.is_empty() {
            enc.write_tag(Tag::Unknown(TAG_GEO_ASCII), ascii)?;
        }
    }
    Ok(())
}
