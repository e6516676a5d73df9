//! Reading a float32 GeoTIFF DEM: the checks on samples, layout, size and compression, then the
//! decoding (the `tiff` crate's, or [`super::tiled_lzw`]'s for tiled LZW).

use std::fs::File;
use std::io::{BufReader, Cursor, Read, Seek};
use std::path::Path;

use tiff::decoder::{ChunkType, Decoder, DecodingResult, Limits};
use tiff::tags::Tag;

use super::COMPRESSION_LZW;
use super::georef::{GeoTiffCrs, read_crs, read_georeferencing};
use super::nodata::read_nodata;
use super::tiled_lzw::{TileLayout, read_tiled_lzw};
use crate::engine::grid::{Grid, GridGeometry};
use crate::engine::terrain::{DemLimits, TerrainError, try_filled};

/// Reads a single-band float32 GeoTIFF DEM (see the [module documentation](super) for what is
/// accepted), within the default [`DemLimits`].
pub fn read_geotiff(path: &Path) -> Result<Grid<f32>, TerrainError> {
    read_geotiff_with(path, &DemLimits::default())
}

/// [`read_geotiff`] within the given limits.
pub fn read_geotiff_with(path: &Path, limits: &DemLimits) -> Result<Grid<f32>, TerrainError> {
    read_geotiff_with_crs(path, limits).map(|(grid, _)| grid)
}

/// [`read_geotiff_with`], also returning the file's coordinate reference system (its GeoKey
/// tags; empty when it has none).
pub fn read_geotiff_with_crs(path: &Path, limits: &DemLimits) -> Result<(Grid<f32>, GeoTiffCrs), TerrainError> {
    let file = File::open(path).map_err(|e| TerrainError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| TerrainError::io(path, e))?.len();
    decode(path, BufReader::new(file), file_len, limits)
}

/// A GeoTIFF DEM held in memory (what [`read_geotiff_with`] reads from a file); errors name the
/// file `<memory>`.
pub fn read_geotiff_bytes(bytes: &[u8], limits: &DemLimits) -> Result<Grid<f32>, TerrainError> {
    decode(Path::new("<memory>"), Cursor::new(bytes), bytes.len() as u64, limits).map(|(grid, _)| grid)
}

/// The most bytes one byte of data in `compression` can decode to: DEFLATE's densest stream
/// expands 1 032-fold; an LZW code of at least 9 bits yields at most 4 096 bytes; a PackBits
/// run is 2 bytes for 128.
fn expansion_bound(compression: u16) -> u64 {
    match compression {
        8 | 32946 => 1032,
        COMPRESSION_LZW => 4096 * 8 / 9 + 1,
        32773 => 64,
        _ => 1,
    }
}

/// Reads the DEM from `reader` (`len` bytes long); `path` names it in errors.
fn decode<R: Read + Seek>(
    path: &Path,
    reader: R,
    len: u64,
    limits: &DemLimits,
) -> Result<(Grid<f32>, GeoTiffCrs), TerrainError> {
    let tiff_err = |what: &str, e: tiff::TiffError| TerrainError::format(path, format!("{what}: {e}"));
    let mut tiff_limits = Limits::default();
    // every strip, tile and the image itself fit in the DEM limit (the defaults, 256 MiB image
    // and 128 MiB strip, would refuse legitimate large DEMs, e.g. one uncompressed strip of 12 000^2)
    tiff_limits.decoding_buffer_size = limits.max_cells.saturating_mul(4);
    tiff_limits.intermediate_buffer_size = limits.max_cells.saturating_mul(4);
    let mut dec = Decoder::new(reader)
        .map_err(|e| tiff_err("not a readable TIFF (or truncated before its first directory)", e))?
        .with_limits(tiff_limits);

    let (width, height) = dec.dimensions().map_err(|e| tiff_err("no image size", e))?;
    let cells = limits.check(path, height as usize, width as usize)?;
    check_samples(path, &mut dec)?;
    let chunks = check_chunks_inside(path, &mut dec, len)?;

    let geo = read_georeferencing(path, &mut dec)?;
    let crs = read_crs(path, &mut dec)?;
    let geometry = GridGeometry::new(height as usize, width as usize, geo.cell_size, geo.origin_x, geo.origin_y)
        .map_err(|e| TerrainError::Grid { path: path.to_path_buf(), source: e })?;

    let nodata = read_nodata(path, &mut dec)?;
    let compression = tag_u16(path, &mut dec, Tag::Compression, "Compression", 1)?;
    if !matches!(compression, 1 | 5 | 8 | 32773 | 32946) {
        return Err(TerrainError::format(
            path,
            format!(
                "compression {} is not supported; use uncompressed, DEFLATE or LZW (gdal_translate -co COMPRESS=DEFLATE)",
                compression_name(compression)
            ),
        ));
    }
    // the chunks must be able to hold every sample (tiles are padded, so this is a lower bound)
    let held: u64 = chunks.counts.iter().fold(0u64, |a, &c| a.saturating_add(c));
    let needed = cells as u64 * 4;
    if compression == 1 && held < needed {
        return Err(TerrainError::format(
            path,
            format!(
                "is truncated: its uncompressed {}s hold {held} bytes but {height} x {width} float32 samples need {needed}",
                if chunks.tiled { "tile" } else { "strip" }
            ),
        ));
    }
    let most = held.saturating_mul(expansion_bound(compression));
    if most < needed {
        return Err(TerrainError::format(
            path,
            format!(
                "claims {height} x {width} float32 samples ({needed} bytes) but its {held} bytes of {} data \
                 decode to at most {most}",
                compression_name(compression)
            ),
        ));
    }
    let tile = if chunks.tiled {
        let (w, h) = (
            tag_u16_or_u32(path, &mut dec, Tag::TileWidth, "TileWidth")?,
            tag_u16_or_u32(path, &mut dec, Tag::TileLength, "TileLength")?,
        );
        // one tile is decoded at a time; each must fit in the limit too
        if w.checked_mul(h).is_none_or(|n| n > limits.max_cells) {
            return Err(TerrainError::format(
                path,
                format!("has tiles of {w} x {h} samples, more than the limit of {} cells", limits.max_cells),
            ));
        }
        Some((w, h))
    } else {
        None
    };
    let mut data = if let Some((tile_w, tile_h)) = tile
        && compression == COMPRESSION_LZW
    {
        let layout = TileLayout {
            width: width as usize,
            height: height as usize,
            tile_w,
            tile_h,
            predictor: tag_u16(path, &mut dec, Tag::Predictor, "Predictor", 1)?,
            big_endian: dec.byte_order() == tiff::tags::ByteOrder::BigEndian,
            max_tile_bytes: limits.max_cells.saturating_mul(4),
        };
        read_tiled_lzw(path, dec.inner(), &layout, &chunks.offsets, &chunks.counts)?
    } else {
        let mut samples = DecodingResult::F32(try_filled(path, cells, 0.0f32)?);
        dec.read_image_bytes(samples.as_buffer(0).as_bytes_mut())
            .map_err(|e| tiff_err("cannot decode the image data", e))?;
        let DecodingResult::F32(v) = samples else {
            return Err(TerrainError::format(path, "the float32 sample buffer changed type while decoding"));
        };
        v
    };
    if data.len() != geometry.len() {
        return Err(TerrainError::format(
            path,
            format!("decoded {} values but the {height} x {width} image needs {}", data.len(), geometry.len()),
        ));
    }
    let mut unknown = 0usize;
    for v in &mut data {
        if !v.is_finite() || Some(*v) == nodata {
            *v = f32::NAN;
            unknown += 1;
        }
    }
    tracing::debug!(path = %path.display(), rows = height, cols = width, cell = geo.cell_size, unknown, "read GeoTIFF DEM");
    let grid =
        Grid::from_vec(geometry, data).map_err(|e| TerrainError::Grid { path: path.to_path_buf(), source: e })?;
    Ok((grid, crs))
}

/// A SHORT tag, `default` when absent.
fn tag_u16<R: Read + Seek>(
    path: &Path,
    dec: &mut Decoder<R>,
    tag: Tag,
    name: &str,
    default: u16,
) -> Result<u16, TerrainError> {
    dec.find_tag_unsigned(tag)
        .map_err(|e| TerrainError::format(path, format!("bad {name} tag: {e}")))
        .map(|v| v.unwrap_or(default))
}

/// A positive SHORT or LONG tag that must be present.
fn tag_u16_or_u32<R: Read + Seek>(
    path: &Path,
    dec: &mut Decoder<R>,
    tag: Tag,
    name: &str,
) -> Result<usize, TerrainError> {
    match dec.find_tag_unsigned::<u32>(tag) {
        Ok(Some(v)) if v > 0 => Ok(v as usize),
        Ok(_) => Err(TerrainError::format(path, format!("no usable {name} tag"))),
        Err(e) => Err(TerrainError::format(path, format!("bad {name} tag: {e}"))),
    }
}

/// Name of a TIFF compression code, for messages.
fn compression_name(code: u16) -> String {
    let name = match code {
        1 => "uncompressed",
        2 => "CCITT RLE",
        3 => "CCITT Group 3 fax",
        4 => "CCITT Group 4 fax",
        5 => "LZW",
        6 | 7 => "JPEG",
        8 | 32946 => "DEFLATE",
        32773 => "PackBits",
        34887 => "LERC",
        34925 => "LZMA",
        50000 => "ZSTD",
        50001 => "WebP",
        _ => return format!("code {code}"),
    };
    format!("{name} (code {code})")
}

/// Human name of a TIFF (SampleFormat, BitsPerSample) pair.
fn sample_name(format: u16, bits: u16) -> String {
    match format {
        1 => format!("uint{bits}"),
        2 => format!("int{bits}"),
        3 => format!("float{bits}"),
        4 => format!("untyped {bits}-bit"),
        5 => format!("complex int{bits}"),
        6 => format!("complex float{bits}"),
        f => format!("{bits}-bit samples of unknown SampleFormat {f}"),
    }
}

/// One band, float32.
fn check_samples<R: Read + Seek>(path: &Path, dec: &mut Decoder<R>) -> Result<(), TerrainError> {
    let tag_err = |tag: &str, e: tiff::TiffError| TerrainError::format(path, format!("bad {tag} tag: {e}"));
    let samples: u16 =
        dec.find_tag_unsigned(Tag::SamplesPerPixel).map_err(|e| tag_err("SamplesPerPixel", e))?.unwrap_or(1);
    if samples != 1 {
        return Err(TerrainError::format(
            path,
            format!(
                "has {samples} bands (samples per pixel); a DEM must be a single band (extract one with gdal_translate -b 1)"
            ),
        ));
    }
    let bits: Vec<u16> =
        dec.find_tag_unsigned_vec(Tag::BitsPerSample).map_err(|e| tag_err("BitsPerSample", e))?.unwrap_or(vec![1]);
    let formats: Vec<u16> =
        dec.find_tag_unsigned_vec(Tag::SampleFormat).map_err(|e| tag_err("SampleFormat", e))?.unwrap_or(vec![1]);
    let (bits, format) = (bits.first().copied().unwrap_or(1), formats.first().copied().unwrap_or(1));
    if (format, bits) != (3, 32) {
        return Err(TerrainError::format(
            path,
            format!(
                "samples are {}; only float32 DEMs are read (convert with gdal_translate -ot Float32)",
                sample_name(format, bits)
            ),
        ));
    }
    Ok(())
}

/// Where the strips or tiles are.
#[derive(Debug)]
struct Chunks {
    tiled: bool,
    offsets: Vec<u64>,
    counts: Vec<u64>,
}

/// Every strip or tile lies inside the file: a truncated file is named as such, not as a
/// decoding error deep inside a decompressor.
fn check_chunks_inside<R: Read + Seek>(
    path: &Path,
    dec: &mut Decoder<R>,
    file_len: u64,
) -> Result<Chunks, TerrainError> {
    let tiled = dec.get_chunk_type() == ChunkType::Tile;
    let (kind, offsets_tag, counts_tag, expected) = match dec.get_chunk_type() {
        ChunkType::Strip => {
            let n = dec.strip_count().map_err(|e| TerrainError::format(path, format!("bad strip layout: {e}")))?;
            ("strip", Tag::StripOffsets, Tag::StripByteCounts, n)
        }
        ChunkType::Tile => {
            let n = dec.tile_count().map_err(|e| TerrainError::format(path, format!("bad tile layout: {e}")))?;
            ("tile", Tag::TileOffsets, Tag::TileByteCounts, n)
        }
    };
    let offsets = dec
        .get_tag_u64_vec(offsets_tag)
        .map_err(|e| TerrainError::format(path, format!("no usable {kind} offsets: {e}")))?;
    let counts = dec
        .get_tag_u64_vec(counts_tag)
        .map_err(|e| TerrainError::format(path, format!("no usable {kind} byte counts: {e}")))?;
    if offsets.len() != counts.len() || (offsets.len() as u64) < u64::from(expected) {
        return Err(TerrainError::format(
            path,
            format!(
                "lists {} {kind} offsets and {} byte counts but the image has {expected} {kind}s",
                offsets.len(),
                counts.len()
            ),
        ));
    }
    for (i, (&off, &count)) in offsets.iter().zip(&counts).enumerate() {
        let end = off.saturating_add(count);
        if end > file_len {
            return Err(TerrainError::format(
                path,
                format!(
                    "is truncated: {kind} {i} of {} occupies bytes {off}..{end} but the file holds {file_len} bytes",
                    offsets.len()
                ),
            ));
        }
    }
    Ok(Chunks { tiled, offsets, counts })
}
