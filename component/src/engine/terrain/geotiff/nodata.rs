//! Nodata: the `GDAL_NODATA` tag read as the value samples are compared with, and written as the
//! text GDAL parses.

use std::io::{Read, Seek};
use std::path::Path;

use tiff::decoder::Decoder;
use tiff::tags::Tag;

use super::TAG_GDAL_NODATA;
use crate::engine::terrain::TerrainError;

/// `GDAL_NODATA` as an f32 (the value samples are compared with), if present.
pub(super) fn read_nodata<R: Read + Seek>(path: &Path, dec: &mut Decoder<R>) -> Result<Option<f32>, TerrainError> {
    let bad = |e: tiff::TiffError| TerrainError::format(path, format!("bad GDAL_NODATA tag: {e}"));
    let Some(v) = dec.find_tag(Tag::Unknown(TAG_GDAL_NODATA)).map_err(bad)? else {
        return Ok(None);
    };
    let text = v.into_string().map_err(bad)?;
    let text = text.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    let value: f64 =
        text.parse().map_err(|_| TerrainError::format(path, format!("GDAL_NODATA {text:?} is not a number")))?;
    // NaN nodata needs no comparison: non-finite samples become NaN anyway.
    Ok(value.is_finite().then_some(value as f32))
}

/// The `GDAL_NODATA` text of a nodata value: "nan" for NaN, the shortest decimal otherwise.
pub(super) fn nodata_text(value: f64) -> String {
    if value.is_nan() { "nan".to_string() } else { value.to_string() }
}
