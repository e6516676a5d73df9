//! Georeferencing: where the grid lies (pixel scale and tie point, or a transformation matrix),
//! the GeoKeys that must say metres, and the coordinate reference system carried from a DEM to
//! the rasters written for it ([`GeoTiffCrs`]).

use std::io::{Read, Seek};
use std::path::Path;

use tiff::decoder::Decoder;
use tiff::tags::Tag;

use super::{
    KEY_MODEL_TYPE, KEY_PROJ_LINEAR_UNITS, KEY_PROJECTED_CRS, KEY_RASTER_TYPE, KEY_VERTICAL_UNITS, TAG_GEO_ASCII,
    TAG_GEO_DOUBLES, TAG_GEOKEYS, TAG_PIXEL_SCALE, TAG_TIEPOINT, TAG_TRANSFORMATION, UNIT_METRE,
};
use crate::engine::math::Real;
use crate::engine::terrain::TerrainError;

/// Relative tolerance when comparing the x and y cell sizes (GDAL round-trips sizes through
/// decimal text, so exactly square pixels can differ in the last bits).
const SQUARE_TOLERANCE: Real = 1e-9;

/// A coordinate reference system as a GeoTIFF holds it: the `GeoKeyDirectoryTag` with the
/// `GeoDoubleParamsTag` and `GeoAsciiParamsTag` its keys point into (GDAL writes an EPSG code
/// there, or the projection's parameters and a citation for a CRS without one). Read from a DEM
/// by [`super::read_geotiff_with_crs`] and written unchanged by the writers, except that the
/// raster type becomes PixelIsArea, since the writers place the grid by its corner.
///
/// Empty ([`GeoTiffCrs::default`]) means a local map frame: no GeoKeys are written.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GeoTiffCrs {
    /// the GeoKeyDirectory: header (version 1, revision 1, minor, key count), then per key
    /// (id, location tag or 0, count, value or offset)
    geokeys: Vec<u16>,
    /// `GeoDoubleParamsTag`
    doubles: Vec<f64>,
    /// `GeoAsciiParamsTag`
    ascii: String,
}

impl GeoTiffCrs {
    /// A projected CRS by its EPSG code (e.g. 32759 for WGS 84 / UTM zone 59S), in metres, the
    /// keys GDAL writes for such a CRS.
    pub fn projected_epsg(code: u16) -> Self {
        let keys: [[u16; 4]; 4] = [
            [KEY_MODEL_TYPE, 0, 1, 1],
            [KEY_RASTER_TYPE, 0, 1, 1],
            [KEY_PROJECTED_CRS, 0, 1, code],
            [KEY_PROJ_LINEAR_UNITS, 0, 1, UNIT_METRE],
        ];
        let mut geokeys = vec![1, 1, 0, keys.len() as u16];
        geokeys.extend(keys.iter().flatten());
        Self { geokeys, doubles: Vec::new(), ascii: String::new() }
    }

    /// No CRS: a local map frame.
    pub fn is_empty(&self) -> bool {
        self.geokeys.is_empty()
    }

    /// The EPSG code of the projected CRS (`ProjectedCSTypeGeoKey`), when the keys give one.
    pub fn projected_epsg_code(&self) -> Option<u16> {
        self.inline_keys().find(|k| k.0 == KEY_PROJECTED_CRS).map(|k| k.1)
    }

    /// (key, value) of the keys stored inline (location 0).
    fn inline_keys(&self) -> impl Iterator<Item = (u16, u16)> + '_ {
        self.geokeys.get(4..).unwrap_or_default().chunks_exact(4).filter(|k| k[1] == 0).map(|k| (k[0], k[3]))
    }

    /// The tags to write: (GeoKeyDirectory with PixelIsArea, doubles, ascii); None when empty.
    pub(super) fn tags(&self) -> Option<(Vec<u16>, &[f64], &str)> {
        if self.is_empty() {
            return None;
        }
        let mut keys = self.geokeys.clone();
        for k in keys.get_mut(4..).unwrap_or_default().chunks_exact_mut(4) {
            if k[0] == KEY_RASTER_TYPE && k[1] == 0 {
                k[3] = 1;
            }
        }
        Some((keys, &self.doubles, &self.ascii))
    }
}

/// The CRS tags of the current image, as they are (checked only for a complete key header).
pub(super) fn read_crs<R: Read + Seek>(path: &Path, dec: &mut Decoder<R>) -> Result<GeoTiffCrs, TerrainError> {
    let bad = |name: &str, e: tiff::TiffError| TerrainError::format(path, format!("bad {name}: {e}"));
    let Some(v) = dec.find_tag(Tag::Unknown(TAG_GEOKEYS)).map_err(|e| bad("GeoKeyDirectoryTag", e))? else {
        return Ok(GeoTiffCrs::default());
    };
    let geokeys = v.into_u16_vec().map_err(|e| bad("GeoKeyDirectoryTag", e))?;
    let n = geokeys.get(3).map_or(0, |&n| usize::from(n));
    let geokeys = geokeys.get(..4 + 4 * n).map(<[u16]>::to_vec).unwrap_or_default();
    let doubles = match dec.find_tag(Tag::Unknown(TAG_GEO_DOUBLES)).map_err(|e| bad("GeoDoubleParamsTag", e))? {
        Some(v) => v.into_f64_vec().map_err(|e| bad("GeoDoubleParamsTag", e))?,
        None => Vec::new(),
    };
    let ascii = match dec.find_tag(Tag::Unknown(TAG_GEO_ASCII)).map_err(|e| bad("GeoAsciiParamsTag", e))? {
        Some(v) => v.into_string().map_err(|e| bad("GeoAsciiParamsTag", e))?,
        None => String::new(),
    };
    Ok(GeoTiffCrs { geokeys, doubles, ascii })
}

/// Top-left corner and cell size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Georef {
    /// cell size, metres
    pub(super) cell_size: Real,
    /// x of the top-left corner of cell (0, 0)
    pub(super) origin_x: Real,
    /// y of the top-left corner of cell (0, 0)
    pub(super) origin_y: Real,
}

fn find_f64s<R: Read + Seek>(
    path: &Path,
    dec: &mut Decoder<R>,
    tag: u16,
    name: &str,
) -> Result<Option<Vec<f64>>, TerrainError> {
    let bad = |e: tiff::TiffError| TerrainError::format(path, format!("bad {name} ({tag}): {e}"));
    match dec.find_tag(Tag::Unknown(tag)).map_err(bad)? {
        Some(v) => Ok(Some(v.into_f64_vec().map_err(bad)?)),
        None => Ok(None),
    }
}

/// The GeoKeyDirectory as (key, value) pairs of the keys stored inline (location 0).
fn read_geokeys<R: Read + Seek>(path: &Path, dec: &mut Decoder<R>) -> Result<Vec<(u16, u16)>, TerrainError> {
    let bad = |e: tiff::TiffError| TerrainError::format(path, format!("bad GeoKeyDirectoryTag: {e}"));
    let Some(v) = dec.find_tag(Tag::Unknown(TAG_GEOKEYS)).map_err(bad)? else {
        return Ok(Vec::new());
    };
    let raw = v.into_u16_vec().map_err(bad)?;
    let Some(&n) = raw.get(3) else {
        return Err(TerrainError::format(path, "GeoKeyDirectoryTag is shorter than its 4-value header"));
    };
    let n = usize::from(n);
    if raw.len() < 4 + 4 * n {
        return Err(TerrainError::format(
            path,
            format!("GeoKeyDirectoryTag announces {n} keys but holds only {} values", raw.len()),
        ));
    }
    Ok(raw[4..4 + 4 * n].chunks_exact(4).filter(|k| k[1] == 0).map(|k| (k[0], k[3])).collect())
}

/// The grid placement: scale + tie point or a transformation, checked north-up, square and metric.
pub(super) fn read_georeferencing<R: Read + Seek>(path: &Path, dec: &mut Decoder<R>) -> Result<Georef, TerrainError> {
    let keys = read_geokeys(path, dec)?;
    let key = |id: u16| keys.iter().find(|k| k.0 == id).map(|k| k.1);
    if key(KEY_MODEL_TYPE) == Some(2) {
        return Err(TerrainError::format(
            path,
            "is in geographic coordinates (degrees); distances must be in metres: reproject it (gdalwarp -t_srs <a metric CRS>)",
        ));
    }
    if let Some(unit) = key(KEY_PROJ_LINEAR_UNITS)
        && unit != UNIT_METRE
    {
        return Err(TerrainError::format(
            path,
            format!("projected units are EPSG unit {unit}, not metres (9001): reproject or rescale it"),
        ));
    }
    if let Some(unit) = key(KEY_VERTICAL_UNITS)
        && unit != UNIT_METRE
    {
        return Err(TerrainError::format(
            path,
            format!("heights are in EPSG unit {unit}, not metres (9001): rescale them to metres"),
        ));
    }
    let pixel_is_point = key(KEY_RASTER_TYPE) == Some(2);

    let scale = find_f64s(path, dec, TAG_PIXEL_SCALE, "ModelPixelScaleTag")?;
    let tie = find_f64s(path, dec, TAG_TIEPOINT, "ModelTiepointTag")?;
    let transform = find_f64s(path, dec, TAG_TRANSFORMATION, "ModelTransformationTag")?;

    // (x of the top-left corner of cell (0,0) or, for PixelIsPoint, of its centre; same for y; sx; sy)
    let (x, y, sx, sy) = match (transform, scale, tie) {
        (Some(m), _, _) => {
            if m.len() < 16 {
                return Err(TerrainError::format(
                    path,
                    format!("ModelTransformationTag holds {} values, a 4 x 4 matrix needs 16", m.len()),
                ));
            }
            let (a, b, d, e, f, h) = (m[0], m[1], m[3], m[4], m[5], m[7]);
            if b != 0.0 || e != 0.0 {
                return Err(TerrainError::format(
                    path,
                    format!(
                        "the ModelTransformationTag rotates or shears the grid (terms {b}, {e}); resample it north-up (gdalwarp)"
                    ),
                ));
            }
            (d, h, a, -f)
        }
        (None, Some(s), Some(t)) => {
            if s.len() < 2 {
                return Err(TerrainError::format(
                    path,
                    format!("ModelPixelScaleTag holds {} values, needs 3", s.len()),
                ));
            }
            if t.len() < 6 || t.len() % 6 != 0 {
                return Err(TerrainError::format(
                    path,
                    format!("ModelTiepointTag holds {} values, needs 6 per tie point", t.len()),
                ));
            }
            if t.len() > 6 {
                tracing::warn!(path = %path.display(), points = t.len() / 6, "several tie points with a pixel scale; using the first");
            }
            let (i, j, x, y) = (t[0], t[1], t[3], t[4]);
            (x - i * s[0], y + j * s[1], s[0], s[1])
        }
        (None, Some(_), None) => {
            return Err(TerrainError::format(
                path,
                "has a ModelPixelScaleTag but no ModelTiepointTag: the grid cannot be placed",
            ));
        }
        (None, None, Some(t)) => {
            return Err(TerrainError::format(
                path,
                format!(
                    "has {} tie points but no ModelPixelScaleTag: tie-point grids (warped rasters) are not supported; \
                     warp it to a regular grid (gdalwarp)",
                    t.len() / 6
                ),
            ));
        }
        (None, None, None) => {
            return Err(TerrainError::format(
                path,
                "has no georeferencing (no ModelPixelScaleTag + ModelTiepointTag nor ModelTransformationTag); \
                 the cell size in metres is unknown: add it (gdal_translate -a_ullr ...) or use a .f32 with a .json sidecar",
            ));
        }
    };
    if !(sx.is_finite() && sy.is_finite() && x.is_finite() && y.is_finite()) {
        return Err(TerrainError::format(
            path,
            format!("georeferencing is not finite (origin {x}, {y}; cell {sx} x {sy})"),
        ));
    }
    if sy < 0.0 && sx > 0.0 {
        return Err(TerrainError::format(
            path,
            "rows run south to north (negative y pixel size); flip it north-up first (gdalwarp)",
        ));
    }
    if !(sx > 0.0 && sy > 0.0) {
        return Err(TerrainError::format(path, format!("cell size {sx} x {sy} is not positive")));
    }
    if (sx - sy).abs() > SQUARE_TOLERANCE * sx.max(sy) {
        return Err(TerrainError::format(
            path,
            format!("pixels are not square ({sx} x {sy}); resample it (gdalwarp -tr S S)"),
        ));
    }
    let s = sx;
    let (origin_x, origin_y) = if pixel_is_point { (x - 0.5 * s, y + 0.5 * s) } else { (x, y) };
    Ok(Georef { cell_size: s, origin_x, origin_y })
}
