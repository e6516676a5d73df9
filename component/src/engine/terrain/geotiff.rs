//! GeoTIFF: a float32 DEM reader and float32 / u8 writers.
//!
//! # Reading
//!
//! [`read_geotiff`] accepts single-band float32 GeoTIFFs, striped or tiled, uncompressed, DEFLATE
//! (codes 8 and 32946), LZW or PackBits, with or without a horizontal / floating-point predictor,
//! in either byte order. Decoding is the `tiff` crate's, except tiled LZW: `tiff` 0.11.3 fails
//! on some partial edge tiles ("no lzw end code found", image-rs/image-tiff#395, fixed upstream
//! after that release), so tiled LZW is decoded here (a small TIFF LZW decoder and the
//! horizontal / floating-point predictors, both checked against the crate's encoder in the
//! tests). Georeferencing comes from
//! `ModelPixelScaleTag` (33550) + `ModelTiepointTag` (33922), or from `ModelTransformationTag`
//! (34264). `GDAL_NODATA` (42113) values and non-finite values become NaN. When the
//! `GeoKeyDirectoryTag` (34735) says `GTRasterTypeGeoKey` (1025) = 2 (PixelIsPoint), the tie point
//! names a cell centre, so the top-left corner is half a cell further north-west (what GDAL does).
//!
//! Refused, each with a message that names what was found:
//! * sample formats other than 32-bit IEEE float (uint8, int16, float64, ...);
//! * more than one sample per pixel (multi-band);
//! * other compressions (JPEG, ZSTD, LERC, WebP, LZMA, fax: named with their code);
//! * files whose strips or tiles run past the end of the file (truncated);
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
//!
//! # Writing
//!
//! [`write_geotiff_f32`] and [`write_geotiff_u8`] write one striped band, DEFLATE-compressed by
//! default ([`GeoTiffCompression`]), with `ModelPixelScaleTag` and `ModelTiepointTag` (PixelIsArea)
//! so GDAL and QGIS place them, and no CRS (the map frame is local). The float32 writer adds
//! `GDAL_NODATA = "nan"` so NaN cells read back as nodata. Files are encoded in memory and written
//! in one call, so an encoding error never leaves a half-written file behind.

use std::fs::File;
use std::io::{BufReader, Cursor};
use std::path::Path;

use tiff::decoder::{ChunkType, Decoder, DecodingResult, Limits};
use tiff::encoder::{Compression, DeflateLevel, TiffEncoder, colortype};
use tiff::tags::Tag;

use super::TerrainError;
use crate::engine::grid::{Grid, GridGeometry, MAX_CELLS};
use crate::engine::math::Real;

/// `ModelPixelScaleTag`: (sx, sy, sz).
const TAG_PIXEL_SCALE: u16 = 33550;
/// `ModelTiepointTag`: (i, j, k, x, y, z) per tie point.
const TAG_TIEPOINT: u16 = 33922;
/// `ModelTransformationTag`: a row-major 4 x 4 matrix.
const TAG_TRANSFORMATION: u16 = 34264;
/// `GeoKeyDirectoryTag`.
const TAG_GEOKEYS: u16 = 34735;
/// `GDAL_NODATA`: the nodata value as ASCII.
const TAG_GDAL_NODATA: u16 = 42113;

/// `GTModelTypeGeoKey`: 1 projected, 2 geographic, 3 geocentric.
const KEY_MODEL_TYPE: u16 = 1024;
/// `GTRasterTypeGeoKey`: 1 PixelIsArea, 2 PixelIsPoint.
const KEY_RASTER_TYPE: u16 = 1025;
/// `ProjLinearUnitsGeoKey`: 9001 is the metre.
const KEY_PROJ_LINEAR_UNITS: u16 = 3076;
/// `VerticalUnitsGeoKey`: units of the heights.
const KEY_VERTICAL_UNITS: u16 = 4099;
/// EPSG unit code of the metre.
const UNIT_METRE: u16 = 9001;

/// Relative tolerance when comparing the x and y cell sizes (GDAL round-trips sizes through
/// decimal text, so exactly square pixels can differ in the last bits).
const SQUARE_TOLERANCE: Real = 1e-9;

/// How [`write_geotiff_f32_with`] and [`write_geotiff_u8_with`] compress the strips.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GeoTiffCompression {
    /// No compression: the most widely readable layout.
    None,
    /// DEFLATE (TIFF compression 8), default level: read by GDAL, QGIS and libtiff.
    #[default]
    Deflate,
}

/// Reads a single-band float32 GeoTIFF DEM (see the module documentation for what is accepted).
pub fn read_geotiff(path: &Path) -> Result<Grid<f32>, TerrainError> {
    let file = File::open(path).map_err(|e| TerrainError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| TerrainError::io(path, e))?.len();
    let tiff_err = |what: &str, e: tiff::TiffError| TerrainError::format(path, format!("{what}: {e}"));
    let mut limits = Limits::default();
    // the grid size is checked against MAX_CELLS before decoding; the defaults (256 MiB image,
    // 128 MiB strip) would refuse legitimate large DEMs, e.g. one uncompressed strip of 12 000^2
    limits.decoding_buffer_size = MAX_CELLS.saturating_mul(4);
    limits.intermediate_buffer_size = MAX_CELLS.saturating_mul(4);
    let mut dec = Decoder::new(BufReader::new(file))
        .map_err(|e| tiff_err("not a readable TIFF (or truncated before its first directory)", e))?
        .with_limits(limits);

    let (width, height) = dec.dimensions().map_err(|e| tiff_err("no image size", e))?;
    check_samples(path, &mut dec)?;
    let chunks = check_chunks_inside(path, &mut dec, file_len)?;

    let geo = read_georeferencing(path, &mut dec)?;
    let geometry = GridGeometry::new(height as usize, width as usize, geo.cell_size, geo.origin_x, geo.origin_y)
        .map_err(|e| TerrainError::Grid { path: path.to_path_buf(), source: e })?;

    let nodata = read_nodata(path, &mut dec)?;
    let tag_u16 = |dec: &mut Decoder<_>, tag: Tag, name: &str, default: u16| -> Result<u16, TerrainError> {
        dec.find_tag_unsigned(tag)
            .map_err(|e| TerrainError::format(path, format!("bad {name} tag: {e}")))
            .map(|v| v.unwrap_or(default))
    };
    let compression = tag_u16(&mut dec, Tag::Compression, "Compression", 1)?;
    if !matches!(compression, 1 | 5 | 8 | 32773 | 32946) {
        return Err(TerrainError::format(
            path,
            format!(
                "compression {} is not supported; use uncompressed, DEFLATE or LZW (gdal_translate -co COMPRESS=DEFLATE)",
                compression_name(compression)
            ),
        ));
    }
    if compression == 1 {
        // uncompressed chunks must hold every sample (tiles are padded, so this is a lower bound)
        let held: u64 = chunks.counts.iter().fold(0u64, |a, &c| a.saturating_add(c));
        let needed = geometry.len() as u64 * 4;
        if held < needed {
            return Err(TerrainError::format(
                path,
                format!(
                    "is truncated: its uncompressed {}s hold {held} bytes but {height} x {width} float32 samples need {needed}",
                    if chunks.tiled { "tile" } else { "strip" }
                ),
            ));
        }
    }
    let mut data = if chunks.tiled && compression == COMPRESSION_LZW {
        // tiff 0.11.3 fails on some LZW edge tiles ("no lzw end code found", image-rs/image-tiff#395,
        // fixed upstream after 0.11.3); decode tiled LZW here until a fixed release is out.
        let predictor = tag_u16(&mut dec, Tag::Predictor, "Predictor", 1)?;
        let tile_w = tag_u16_or_u32(path, &mut dec, Tag::TileWidth, "TileWidth")?;
        let tile_h = tag_u16_or_u32(path, &mut dec, Tag::TileLength, "TileLength")?;
        let layout = TileLayout { width: width as usize, height: height as usize, tile_w, tile_h, predictor };
        read_tiled_lzw(path, &layout, &chunks)?
    } else {
        match dec.read_image().map_err(|e| tiff_err("cannot decode the image data", e))? {
            DecodingResult::F32(v) => v,
            other => {
                return Err(TerrainError::format(
                    path,
                    format!("decoded to {} samples, expected float32", result_name(&other)),
                ));
            }
        }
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
    Grid::from_vec(geometry, data).map_err(|e| TerrainError::Grid { path: path.to_path_buf(), source: e })
}

/// Name of a TIFF compression code, for messages.
fn compression_name(code: u16) -> String {
    let name = match code {
        2 => "CCITT RLE",
        3 => "CCITT Group 3 fax",
        4 => "CCITT Group 4 fax",
        6 | 7 => "JPEG",
        34887 => "LERC",
        34925 => "LZMA",
        50000 => "ZSTD",
        50001 => "WebP",
        _ => return format!("code {code}"),
    };
    format!("{name} (code {code})")
}

/// Name of a decoded buffer's sample type.
fn result_name(r: &DecodingResult) -> &'static str {
    match r {
        DecodingResult::U8(_) => "uint8",
        DecodingResult::U16(_) => "uint16",
        DecodingResult::U32(_) => "uint32",
        DecodingResult::U64(_) => "uint64",
        DecodingResult::F16(_) => "float16",
        DecodingResult::F32(_) => "float32",
        DecodingResult::F64(_) => "float64",
        DecodingResult::I8(_) => "int8",
        DecodingResult::I16(_) => "int16",
        DecodingResult::I32(_) => "int32",
        DecodingResult::I64(_) => "int64",
    }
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
fn check_samples<R: std::io::Read + std::io::Seek>(path: &Path, dec: &mut Decoder<R>) -> Result<(), TerrainError> {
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

/// Every strip or tile lies inside the file: a truncated file is named as such, not as a
/// decoding error deep inside a decompressor.
fn check_chunks_inside<R: std::io::Read + std::io::Seek>(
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

/// Where the strips or tiles are.
#[derive(Debug)]
struct Chunks {
    tiled: bool,
    offsets: Vec<u64>,
    counts: Vec<u64>,
}

/// TIFF compression code of LZW.
const COMPRESSION_LZW: u16 = 5;

fn tag_u16_or_u32<R: std::io::Read + std::io::Seek>(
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

/// The geometry of a tiled image.
#[derive(Debug)]
struct TileLayout {
    width: usize,
    height: usize,
    tile_w: usize,
    tile_h: usize,
    predictor: u16,
}

/// Decodes a tiled LZW float32 image (any predictor) into row-major samples.
fn read_tiled_lzw(path: &Path, l: &TileLayout, chunks: &Chunks) -> Result<Vec<f32>, TerrainError> {
    use std::io::{Read, Seek, SeekFrom};
    if !matches!(l.predictor, 1..=3) {
        return Err(TerrainError::format(path, format!("unknown TIFF predictor {}", l.predictor)));
    }
    let tile_bytes = l
        .tile_w
        .checked_mul(l.tile_h)
        .and_then(|n| n.checked_mul(4))
        .filter(|&n| n <= 1 << 30)
        .ok_or_else(|| TerrainError::format(path, format!("tiles of {} x {} are too large", l.tile_w, l.tile_h)))?;
    let mut file = File::open(path).map_err(|e| TerrainError::io(path, e))?;
    let mut magic = [0u8; 2];
    file.read_exact(&mut magic).map_err(|e| TerrainError::io(path, e))?;
    let big_endian = &magic == b"MM";
    let across = l.width.div_ceil(l.tile_w);
    let tiles = across * l.height.div_ceil(l.tile_h);
    if tiles > chunks.offsets.len() {
        return Err(TerrainError::format(
            path,
            format!(
                "{} x {} tiles need {tiles} tile offsets, the file lists {}",
                l.tile_w,
                l.tile_h,
                chunks.offsets.len()
            ),
        ));
    }
    let mut out = vec![0.0f32; l.width * l.height];
    let mut packed = Vec::new();
    let mut row = vec![0.0f32; l.tile_w];
    for t in 0..tiles {
        let (off, count) = (chunks.offsets[t], chunks.counts[t]);
        packed.resize(count as usize, 0);
        file.seek(SeekFrom::Start(off)).map_err(|e| TerrainError::io(path, e))?;
        file.read_exact(&mut packed).map_err(|e| TerrainError::io(path, e))?;
        let mut bytes = lzw_decode(&packed, tile_bytes)
            .map_err(|reason| TerrainError::format(path, format!("tile {t}: bad LZW data: {reason}")))?;
        if bytes.len() < tile_bytes {
            return Err(TerrainError::format(
                path,
                format!("tile {t}: LZW data decodes to {} bytes, a tile needs {tile_bytes}", bytes.len()),
            ));
        }
        let (tx, ty) = (t % across, t / across);
        let (c0, r0) = (tx * l.tile_w, ty * l.tile_h);
        for (tr, raw) in
            bytes.chunks_exact_mut(4 * l.tile_w).enumerate().take(l.height.saturating_sub(r0).min(l.tile_h))
        {
            unpredict_row(raw, &mut row, l.predictor, big_endian);
            let n = l.width.saturating_sub(c0).min(l.tile_w);
            let dst = (r0 + tr) * l.width + c0;
            out[dst..dst + n].copy_from_slice(&row[..n]);
        }
    }
    Ok(out)
}

/// Undoes the predictor on one row of `row.len()` float32 samples held in `raw` (file bytes).
fn unpredict_row(raw: &mut [u8], row: &mut [f32], predictor: u16, big_endian: bool) {
    let word = |b: &[u8]| {
        let b = [b[0], b[1], b[2], b[3]];
        if big_endian { u32::from_be_bytes(b) } else { u32::from_le_bytes(b) }
    };
    match predictor {
        2 => {
            let mut acc = 0u32;
            for (v, b) in row.iter_mut().zip(raw.chunks_exact(4)) {
                acc = acc.wrapping_add(word(b));
                *v = f32::from_bits(acc);
            }
        }
        3 => {
            // byte-wise differencing over the row, then planes most significant byte first
            for i in 1..raw.len() {
                raw[i] = raw[i].wrapping_add(raw[i - 1]);
            }
            let w = row.len();
            for (i, v) in row.iter_mut().enumerate() {
                *v = f32::from_bits(u32::from_be_bytes([raw[i], raw[w + i], raw[2 * w + i], raw[3 * w + i]]));
            }
        }
        _ => {
            for (v, b) in row.iter_mut().zip(raw.chunks_exact(4)) {
                *v = f32::from_bits(word(b));
            }
        }
    }
}

/// TIFF LZW (MSB-first codes of 9 to 12 bits, early change, clear 256, end 257). Stops at the
/// end code or once `expected` bytes are out (libtiff's rule, so a missing end code is fine).
fn lzw_decode(input: &[u8], expected: usize) -> Result<Vec<u8>, String> {
    const CLEAR: usize = 256;
    const END: usize = 257;
    const MAX_CODES: usize = 4096;
    // per code: (prefix code, last byte, first byte, length)
    let mut table: Vec<(u16, u8, u8, u16)> = Vec::with_capacity(MAX_CODES);
    let reset = |table: &mut Vec<(u16, u8, u8, u16)>| {
        table.clear();
        table.extend((0..=255u8).map(|b| (0, b, b, 1)));
        table.push((0, 0, 0, 0)); // clear
        table.push((0, 0, 0, 0)); // end
    };
    reset(&mut table);
    let mut out: Vec<u8> = Vec::with_capacity(expected);
    let (mut bitbuf, mut nbits, mut pos) = (0u32, 0u32, 0usize);
    let mut width = 9u32;
    let mut prev: Option<usize> = None;
    while out.len() < expected {
        while nbits < width {
            let Some(&b) = input.get(pos) else {
                return Ok(out);
            };
            bitbuf = (bitbuf << 8) | u32::from(b);
            nbits += 8;
            pos += 1;
        }
        let code = ((bitbuf >> (nbits - width)) & ((1 << width) - 1)) as usize;
        nbits -= width;
        if code == CLEAR {
            reset(&mut table);
            width = 9;
            prev = None;
            continue;
        }
        if code == END {
            break;
        }
        let next = table.len();
        let first = match (code < next, prev) {
            (true, _) if !(CLEAR..=END).contains(&code) => table[code].2,
            (false, Some(p)) if code == next => table[p].2,
            (_, None) if code >= CLEAR => return Err(format!("code {code} right after a reset")),
            _ => return Err(format!("code {code} is not yet defined (next is {next})")),
        };
        if let Some(p) = prev
            && next < MAX_CODES
        {
            let len = table[p].3.saturating_add(1);
            table.push((p as u16, first, table[p].2, len));
        }
        // emit the string of `code` (now defined), last byte first
        let len = usize::from(table[code].3);
        let start = out.len();
        out.resize(start + len, 0);
        let mut c = code;
        for i in (0..len).rev() {
            out[start + i] = table[c].1;
            c = usize::from(table[c].0);
        }
        prev = Some(code);
        if table.len() + 1 >= (1 << width) && width < 12 {
            width += 1;
        }
    }
    out.truncate(expected);
    Ok(out)
}

/// Top-left corner and cell size.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Georef {
    cell_size: Real,
    origin_x: Real,
    origin_y: Real,
}

fn find_f64s<R: std::io::Read + std::io::Seek>(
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
fn read_geokeys<R: std::io::Read + std::io::Seek>(
    path: &Path,
    dec: &mut Decoder<R>,
) -> Result<Vec<(u16, u16)>, TerrainError> {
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

fn read_georeferencing<R: std::io::Read + std::io::Seek>(
    path: &Path,
    dec: &mut Decoder<R>,
) -> Result<Georef, TerrainError> {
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

/// `GDAL_NODATA` as an f32 (the value samples are compared with), if present.
fn read_nodata<R: std::io::Read + std::io::Seek>(
    path: &Path,
    dec: &mut Decoder<R>,
) -> Result<Option<f32>, TerrainError> {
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

/// Writes a float32 GeoTIFF (DEFLATE) that [`read_geotiff`], GDAL and QGIS read back in place;
/// NaN cells are marked nodata.
pub fn write_geotiff_f32(path: &Path, grid: &Grid<f32>) -> Result<(), TerrainError> {
    write_geotiff_f32_with(path, grid, GeoTiffCompression::default())
}

/// [`write_geotiff_f32`] with a choice of compression.
pub fn write_geotiff_f32_with(
    path: &Path,
    grid: &Grid<f32>,
    compression: GeoTiffCompression,
) -> Result<(), TerrainError> {
    let bytes = encode(path, grid.geometry(), compression, |enc, w, h| {
        let mut image = enc.new_image::<colortype::Gray32Float>(w, h)?;
        write_georef_tags(image.encoder(), grid.geometry())?;
        image.encoder().write_tag(Tag::Unknown(TAG_GDAL_NODATA), "nan")?;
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
    let bytes = encode(path, geometry, compression, |enc, w, h| {
        let mut image = enc.new_image::<colortype::Gray8>(w, h)?;
        write_georef_tags(image.encoder(), geometry)?;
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

/// ModelPixelScale + ModelTiepoint (PixelIsArea: cell (0, 0)'s top-left corner).
fn write_georef_tags<W: std::io::Write + std::io::Seek, K: tiff::encoder::TiffKind>(
    enc: &mut tiff::encoder::DirectoryEncoder<'_, W, K>,
    g: &GridGeometry,
) -> tiff::TiffResult<()> {
    enc.write_tag(Tag::Unknown(TAG_PIXEL_SCALE), &[g.cell_size, g.cell_size, 0.0][..])?;
    enc.write_tag(Tag::Unknown(TAG_TIEPOINT), &[0.0, 0.0, 0.0, g.origin_x, g.origin_y, 0.0][..])?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use tiff::encoder::compression::{CompressionAlgorithm, Deflate, Lzw};

    use super::*;
    use crate::engine::terrain::raw::read_raw_f32;

    fn data_dir() -> PathBuf {
        crate::test_data::dir()
    }

    /// A per-test temporary directory, removed on drop.
    struct TempDir(PathBuf);
    impl TempDir {
        fn new(name: &str) -> Self {
            let p = std::env::temp_dir().join(format!("covrank-geotiff-{name}-{}", std::process::id()));
            std::fs::create_dir_all(&p).expect("temp dir");
            TempDir(p)
        }
        fn join(&self, f: &str) -> PathBuf {
            self.0.join(f)
        }
    }
    impl Drop for TempDir {
        fn drop(&mut self) {
            std::fs::remove_dir_all(&self.0).ok();
        }
    }

    fn bits_equal(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
    }

    fn volcano() -> Grid<f32> {
        read_raw_f32(&data_dir().join("volcano_maungawhau_10m.f32")).expect("volcano .f32")
    }

    /// Georeferencing tags as a test fixture wants them.
    #[derive(Clone, Copy)]
    enum Georef2 {
        ScaleTie { sx: f64, sy: f64, x: f64, y: f64 },
        Transform([f64; 16]),
        None,
    }

    fn scale_tie(g: &GridGeometry) -> Georef2 {
        Georef2::ScaleTie { sx: g.cell_size, sy: g.cell_size, x: g.origin_x, y: g.origin_y }
    }

    fn write_fixture_tags<W: std::io::Write + std::io::Seek, K: tiff::encoder::TiffKind>(
        enc: &mut tiff::encoder::DirectoryEncoder<'_, W, K>,
        geo: Georef2,
        geokeys: Option<&[u16]>,
        nodata: Option<&str>,
    ) {
        match geo {
            Georef2::ScaleTie { sx, sy, x, y } => {
                enc.write_tag(Tag::Unknown(TAG_PIXEL_SCALE), &[sx, sy, 0.0][..]).expect("scale");
                enc.write_tag(Tag::Unknown(TAG_TIEPOINT), &[0.0, 0.0, 0.0, x, y, 0.0][..]).expect("tie");
            }
            Georef2::Transform(m) => enc.write_tag(Tag::Unknown(TAG_TRANSFORMATION), &m[..]).expect("transform"),
            Georef2::None => {}
        }
        if let Some(k) = geokeys {
            enc.write_tag(Tag::Unknown(TAG_GEOKEYS), k).expect("geokeys");
        }
        if let Some(n) = nodata {
            enc.write_tag(Tag::Unknown(TAG_GDAL_NODATA), n).expect("nodata");
        }
    }

    /// A striped float32 fixture through the `tiff` encoder.
    fn write_striped(
        path: &Path,
        grid: &Grid<f32>,
        compression: Compression,
        rows_per_strip: u32,
        geo: Georef2,
        geokeys: Option<&[u16]>,
        nodata: Option<&str>,
    ) {
        let mut file = File::create(path).expect("create fixture");
        let mut enc = TiffEncoder::new(&mut file).expect("encoder").with_compression(compression);
        let (w, h) = (grid.cols() as u32, grid.rows() as u32);
        let mut image = enc.new_image::<colortype::Gray32Float>(w, h).expect("image");
        image.rows_per_strip(rows_per_strip).expect("rows per strip");
        write_fixture_tags(image.encoder(), geo, geokeys, nodata);
        image.write_data(grid.data()).expect("data");
    }

    /// A tiled float32 fixture: tiles compressed here (padded to full tiles, as TIFF requires) and
    /// written with the `tiff` crate's low-level directory encoder.
    fn write_tiled(path: &Path, grid: &Grid<f32>, method: u16, tile: u32, predictor: u16) {
        let (w, h) = (grid.cols() as u32, grid.rows() as u32);
        let mut file = File::create(path).expect("create fixture");
        let mut enc = TiffEncoder::new(&mut file).expect("encoder");
        let mut dir = enc.image_directory().expect("directory");
        let (mut offsets, mut counts) = (Vec::new(), Vec::new());
        for ty in 0..h.div_ceil(tile) {
            for tx in 0..w.div_ceil(tile) {
                let mut raw = Vec::new();
                for r in ty * tile..(ty + 1) * tile {
                    let row: Vec<f32> = (tx * tile..(tx + 1) * tile)
                        .map(|c| if r < h && c < w { grid.at(r as usize, c as usize) } else { -1.0e6 })
                        .collect();
                    raw.extend_from_slice(&predict_row(&row, predictor));
                }
                let mut packed = Vec::new();
                match method {
                    1 => packed = raw,
                    5 => {
                        Lzw.write_to(&mut packed, &raw).expect("lzw");
                    }
                    8 => {
                        Deflate::default().write_to(&mut packed, &raw).expect("deflate");
                    }
                    m => panic!("fixture compression {m}"),
                }
                offsets.push(dir.write_data(&packed[..]).expect("tile data") as u32);
                counts.push(packed.len() as u32);
            }
        }
        dir.write_tag(Tag::ImageWidth, w).expect("tag");
        dir.write_tag(Tag::ImageLength, h).expect("tag");
        dir.write_tag(Tag::BitsPerSample, 32u16).expect("tag");
        dir.write_tag(Tag::Compression, method).expect("tag");
        dir.write_tag(Tag::PhotometricInterpretation, 1u16).expect("tag");
        dir.write_tag(Tag::SamplesPerPixel, 1u16).expect("tag");
        dir.write_tag(Tag::SampleFormat, 3u16).expect("tag");
        dir.write_tag(Tag::Predictor, predictor).expect("tag");
        dir.write_tag(Tag::TileWidth, tile).expect("tag");
        dir.write_tag(Tag::TileLength, tile).expect("tag");
        dir.write_tag(Tag::TileOffsets, &offsets[..]).expect("tag");
        dir.write_tag(Tag::TileByteCounts, &counts[..]).expect("tag");
        write_fixture_tags(&mut dir, scale_tie(grid.geometry()), None, None);
        dir.finish().expect("finish");
    }

    /// The forward TIFF predictor (1 none, 2 horizontal on 32-bit words, 3 floating point) of one
    /// row, in native byte order as the `tiff` encoder writes.
    fn predict_row(row: &[f32], predictor: u16) -> Vec<u8> {
        match predictor {
            1 => row.iter().flat_map(|v| v.to_ne_bytes()).collect(),
            2 => {
                let bits: Vec<u32> = row.iter().map(|v| v.to_bits()).collect();
                let mut d = bits.clone();
                for j in 1..bits.len() {
                    d[j] = bits[j].wrapping_sub(bits[j - 1]);
                }
                d.iter().flat_map(|v| v.to_ne_bytes()).collect()
            }
            3 => {
                let w = row.len();
                let mut b = vec![0u8; 4 * w];
                for (j, v) in row.iter().enumerate() {
                    for (k, byte) in v.to_be_bytes().into_iter().enumerate() {
                        b[k * w + j] = byte;
                    }
                }
                for i in (1..b.len()).rev() {
                    b[i] = b[i].wrapping_sub(b[i - 1]);
                }
                b
            }
            p => panic!("fixture predictor {p}"),
        }
    }

    #[test]
    fn the_lzw_decoder_handles_resets_long_runs_and_a_missing_end_code() {
        // compress with the `tiff` crate's encoder (weezl), decode with ours
        let inputs: Vec<Vec<u8>> = vec![
            vec![],
            vec![7],
            vec![0; 100_000], // KwKwK runs, table fills and resets
            (0..200_000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect(), // noise: many resets
            b"TOBEORNOTTOBEORTOBEORNOT#".repeat(500),
        ];
        for input in inputs {
            let mut packed = Vec::new();
            Lzw.write_to(&mut packed, &input).expect("lzw");
            assert_eq!(lzw_decode(&packed, input.len()).expect("decodes"), input);
            // asking for less stops early; a stream cut short returns what it has
            if input.len() > 10 {
                assert_eq!(lzw_decode(&packed, 10).expect("decodes"), input[..10]);
                let short = lzw_decode(&packed[..packed.len() / 2], input.len()).expect("partial");
                assert!(short.len() < input.len() && input.starts_with(&short));
            }
        }
        assert!(lzw_decode(&[0xFF, 0xFF, 0xFF], 10).is_err(), "code 511 right after the start");
    }

    #[test]
    fn the_shared_geotiffs_decode_bit_identical_to_their_f32() {
        for name in ["volcano_maungawhau_10m", "bci_bei_elev_5m", "jacksboro_tm_90m_330x330"] {
            let tif = read_geotiff(&data_dir().join(format!("{name}.tif"))).expect(name);
            let raw = read_raw_f32(&data_dir().join(format!("{name}.f32"))).expect(name);
            assert_eq!(tif.geometry(), raw.geometry(), "{name}");
            assert!(bits_equal(tif.data(), raw.data()), "{name}: values differ");
        }
    }

    #[test]
    fn deflate_lzw_and_strip_layouts_decode_exactly() {
        let dir = TempDir::new("strips");
        let v = volcano();
        let layouts = [
            ("none.tif", Compression::Uncompressed, 1),
            ("deflate.tif", Compression::Deflate(DeflateLevel::Best), 10),
            ("lzw.tif", Compression::Lzw, 7),
            ("packbits.tif", Compression::Packbits, 1),
            ("lzw_one_strip.tif", Compression::Lzw, 1000),
        ];
        for (name, compression, rps) in layouts {
            let p = dir.join(name);
            write_striped(&p, &v, compression, rps, scale_tie(v.geometry()), None, None);
            let g = read_geotiff(&p).expect(name);
            assert_eq!(g.geometry(), v.geometry(), "{name}");
            assert!(bits_equal(g.data(), v.data()), "{name}: values differ");
        }
    }

    #[test]
    fn tiled_layouts_with_partial_edge_tiles_decode_exactly() {
        let dir = TempDir::new("tiles");
        let v = volcano(); // 87 x 61: 16-cell tiles leave partial tiles on the south and east edges
        let cases = [
            ("tiles_none.tif", 1, 16, 1),
            ("tiles_deflate.tif", 8, 16, 1),
            ("tiles_deflate_fp.tif", 8, 32, 3),
            // 16-cell LZW tiles of the volcano trip tiff 0.11.3's LZW reader on an edge tile
            ("tiles_lzw.tif", 5, 16, 1),
            ("tiles_lzw_h.tif", 5, 16, 2),
            ("tiles_lzw_fp.tif", 5, 48, 3),
            ("tiles_lzw_one.tif", 5, 96, 1),
        ];
        for (name, method, tile, predictor) in cases {
            let p = dir.join(name);
            write_tiled(&p, &v, method, tile, predictor);
            let g = read_geotiff(&p).expect(name);
            assert_eq!(g.geometry(), v.geometry(), "{name}");
            assert!(bits_equal(g.data(), v.data()), "{name}: values differ");
        }
    }

    #[test]
    fn nodata_and_non_finite_values_become_nan() {
        let dir = TempDir::new("nodata");
        let geo = GridGeometry::new(2, 3, 1.0, 5.0, 10.0).expect("geometry");
        let g = Grid::from_vec(geo, vec![1.0, -9999.0, f32::INFINITY, f32::NAN, -9999.5, 3.0]).expect("grid");
        let p = dir.join("nodata.tif");
        write_striped(&p, &g, Compression::Uncompressed, 1, scale_tie(&geo), None, Some("-9999"));
        let r = read_geotiff(&p).expect("reads");
        assert!(bits_equal(r.data(), &[1.0, f32::NAN, f32::NAN, f32::NAN, -9999.5, 3.0]), "{:?}", r.data());
        write_striped(&p, &g, Compression::Uncompressed, 1, scale_tie(&geo), None, Some("cheese"));
        let err = read_geotiff(&p).expect_err("bad nodata");
        assert!(err.to_string().contains("GDAL_NODATA \"cheese\""), "{err}");
    }

    #[test]
    fn pixel_is_point_shifts_the_origin_by_half_a_cell() {
        let dir = TempDir::new("point");
        let v = volcano();
        let g = v.geometry();
        let p = dir.join("point.tif");
        // version 1.1.0, 2 keys: GTModelType = projected, GTRasterType = PixelIsPoint
        let keys = [1, 1, 0, 2, KEY_MODEL_TYPE, 0, 1, 1, KEY_RASTER_TYPE, 0, 1, 2];
        write_striped(&p, &v, Compression::Uncompressed, 8, scale_tie(g), Some(&keys), None);
        let r = read_geotiff(&p).expect("reads");
        assert_eq!(r.geometry().origin_x, g.origin_x - 5.0);
        assert_eq!(r.geometry().origin_y, g.origin_y + 5.0);
        let area = [1, 1, 0, 1, KEY_RASTER_TYPE, 0, 1, 1];
        write_striped(&p, &v, Compression::Uncompressed, 8, scale_tie(g), Some(&area), None);
        assert_eq!(read_geotiff(&p).expect("reads").geometry(), g);
    }

    #[test]
    fn a_model_transformation_places_the_grid_like_scale_and_tiepoint() {
        let dir = TempDir::new("transform");
        let v = volcano();
        let g = v.geometry();
        let p = dir.join("transform.tif");
        let s = g.cell_size;
        #[rustfmt::skip]
        let m = [s, 0.0, 0.0, g.origin_x,  0.0, -s, 0.0, g.origin_y,  0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 1.0];
        write_striped(&p, &v, Compression::Lzw, 8, Georef2::Transform(m), None, None);
        let r = read_geotiff(&p).expect("reads");
        assert_eq!(r.geometry(), g);
        assert!(bits_equal(r.data(), v.data()));

        let mut rotated = m;
        rotated[1] = 0.5;
        write_striped(&p, &v, Compression::Lzw, 8, Georef2::Transform(rotated), None, None);
        let err = read_geotiff(&p).expect_err("rotated");
        assert!(err.to_string().contains("rotates or shears"), "{err}");

        let mut south_up = m;
        south_up[5] = s;
        write_striped(&p, &v, Compression::Lzw, 8, Georef2::Transform(south_up), None, None);
        let err = read_geotiff(&p).expect_err("south up");
        assert!(err.to_string().contains("south to north"), "{err}");
    }

    #[test]
    fn bad_georeferencing_is_refused_by_name() {
        let dir = TempDir::new("georef");
        let geo = GridGeometry::new(3, 3, 1.0, 0.0, 3.0).expect("geometry");
        let g = Grid::filled(geo, 1.0f32);
        let p = dir.join("g.tif");
        let cases: [(Georef2, Option<&[u16]>, &str); 7] = [
            (Georef2::ScaleTie { sx: 1.0, sy: 2.0, x: 0.0, y: 3.0 }, None, "not square (1 x 2)"),
            (Georef2::None, None, "has no georeferencing"),
            (Georef2::ScaleTie { sx: 0.0, sy: 0.0, x: 0.0, y: 3.0 }, None, "is not positive"),
            (scale_tie(&geo), Some(&[1, 1, 0, 1, KEY_MODEL_TYPE, 0, 1, 2]), "geographic coordinates"),
            (scale_tie(&geo), Some(&[1, 1, 0, 1, KEY_PROJ_LINEAR_UNITS, 0, 1, 9002]), "EPSG unit 9002"),
            (scale_tie(&geo), Some(&[1, 1, 0, 1, KEY_VERTICAL_UNITS, 0, 1, 9003]), "heights are in EPSG unit 9003"),
            (scale_tie(&geo), Some(&[1, 1, 0, 2]), "announces 2 keys but holds only 4 values"),
        ];
        for (georef, keys, needle) in cases {
            write_striped(&p, &g, Compression::Uncompressed, 1, georef, keys, None);
            let err = read_geotiff(&p).expect_err(needle);
            assert!(err.to_string().contains(needle), "expected {needle:?} in {err}");
        }
        // scale without tie point
        let mut file = File::create(&p).expect("create");
        let mut enc = TiffEncoder::new(&mut file).expect("encoder");
        let mut image = enc.new_image::<colortype::Gray32Float>(3, 3).expect("image");
        image.encoder().write_tag(Tag::Unknown(TAG_PIXEL_SCALE), &[1.0f64, 1.0, 0.0][..]).expect("scale");
        image.write_data(g.data()).expect("data");
        drop(file);
        let err = read_geotiff(&p).expect_err("no tie point");
        assert!(err.to_string().contains("no ModelTiepointTag"), "{err}");
    }

    #[test]
    fn other_sample_formats_and_bands_are_refused_by_name() {
        let dir = TempDir::new("formats");
        let geo = GridGeometry::new(2, 2, 1.0, 0.0, 2.0).expect("geometry");
        let p = dir.join("f.tif");
        macro_rules! fixture {
            ($color:ty, $data:expr) => {{
                let mut file = File::create(&p).expect("create");
                let mut enc = TiffEncoder::new(&mut file).expect("encoder");
                let mut image = enc.new_image::<$color>(2, 2).expect("image");
                write_fixture_tags(image.encoder(), scale_tie(&geo), None, None);
                image.write_data($data).expect("data");
            }};
        }
        fixture!(colortype::GrayI16, &[1i16, 2, 3, 4]);
        let err = read_geotiff(&p).expect_err("int16");
        assert!(err.to_string().contains("samples are int16"), "{err}");
        fixture!(colortype::Gray64Float, &[1.0f64, 2.0, 3.0, 4.0]);
        let err = read_geotiff(&p).expect_err("float64");
        assert!(err.to_string().contains("samples are float64"), "{err}");
        fixture!(colortype::Gray8, &[1u8, 2, 3, 4]);
        let err = read_geotiff(&p).expect_err("uint8");
        assert!(err.to_string().contains("samples are uint8"), "{err}");
        fixture!(colortype::RGB32Float, &[0.0f32; 12]);
        let err = read_geotiff(&p).expect_err("rgb");
        assert!(err.to_string().contains("has 3 bands"), "{err}");
    }

    #[test]
    fn a_truncated_file_is_named_truncated() {
        let dir = TempDir::new("truncated");
        let bytes = std::fs::read(data_dir().join("volcano_maungawhau_10m.tif")).expect("volcano tif");
        let p = dir.join("chopped.tif");
        std::fs::write(&p, &bytes[..bytes.len() / 2]).expect("write");
        let err = read_geotiff(&p).expect_err("half a file");
        assert!(err.to_string().contains("is truncated: strip"), "{err}");
        std::fs::write(&p, &bytes[..bytes.len() - 1]).expect("write");
        let err = read_geotiff(&p).expect_err("one byte short");
        assert!(err.to_string().contains("is truncated"), "{err}");
        std::fs::write(&p, &bytes[..6]).expect("write");
        let err = read_geotiff(&p).expect_err("header only");
        assert!(err.to_string().contains("not a readable TIFF"), "{err}");
        // strip byte counts that do not cover the image (the first strip's count halved)
        let mut lying = bytes.clone();
        let le16 = |b: &[u8], at: usize| u16::from_le_bytes([b[at], b[at + 1]]) as usize;
        let le32 = |b: &[u8], at: usize| u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]) as usize;
        let ifd = le32(&lying, 4);
        let entry = (0..le16(&lying, ifd)).map(|e| ifd + 2 + 12 * e).find(|&at| le16(&lying, at) == 279);
        let entry = entry.expect("StripByteCounts");
        let (ty, count) = (le16(&lying, entry + 2), le32(&lying, entry + 4));
        assert!(count > 1, "volcano has several strips");
        let first = le32(&lying, entry + 8); // the values live elsewhere when there are several
        match ty {
            3 => {
                let half = (le16(&lying, first) / 2) as u16;
                lying[first..first + 2].copy_from_slice(&half.to_le_bytes());
            }
            4 => {
                let half = (le32(&lying, first) / 2) as u32;
                lying[first..first + 4].copy_from_slice(&half.to_le_bytes());
            }
            t => panic!("StripByteCounts of type {t}"),
        }
        std::fs::write(&p, &lying).expect("write");
        let err = read_geotiff(&p).expect_err("too few bytes for the claimed size");
        assert!(err.to_string().contains("is truncated"), "{err}");
        std::fs::write(&p, b"definitely not a tiff").expect("write");
        assert!(read_geotiff(&p).is_err());
        let err = read_geotiff(&dir.join("missing.tif")).expect_err("missing");
        assert!(matches!(err, TerrainError::Io { .. }), "{err}");
    }

    #[test]
    fn the_f32_writer_round_trips_through_the_reader() {
        let dir = TempDir::new("write_f32");
        let mut v = volcano();
        v.set(3, 4, f32::NAN);
        v.set(80, 60, f32::NAN);
        for (name, compression) in [("d.tif", GeoTiffCompression::Deflate), ("n.tif", GeoTiffCompression::None)] {
            let p = dir.join(name);
            write_geotiff_f32_with(&p, &v, compression).expect("write");
            let r = read_geotiff(&p).expect("read back");
            assert_eq!(r.geometry(), v.geometry());
            assert!(bits_equal(r.data(), v.data()), "{name}");
        }
        let p = dir.join("default.tif");
        write_geotiff_f32(&p, &v).expect("write");
        assert!(std::fs::metadata(&p).expect("written").len() < std::fs::metadata(dir.join("n.tif")).expect("n").len());
        // the file carries the tags GDAL reads
        let mut dec = Decoder::new(File::open(&p).expect("open")).expect("decoder");
        assert_eq!(dec.get_tag_u32(Tag::Compression).expect("compression"), 8);
        assert_eq!(dec.get_tag_ascii_string(Tag::Unknown(TAG_GDAL_NODATA)).expect("nodata"), "nan");
    }

    #[test]
    fn the_u8_writer_places_the_grid_and_keeps_the_values() {
        let dir = TempDir::new("write_u8");
        let geo = GridGeometry::new(3, 4, 0.25, -1.5, 7.0).expect("geometry");
        let values: Vec<u8> = (0..12).map(|i| (i % 3) as u8).collect();
        let p = dir.join("vs.tif");
        write_geotiff_u8(&p, &geo, &values).expect("write");
        let mut dec = Decoder::new(File::open(&p).expect("open")).expect("decoder");
        assert_eq!(dec.dimensions().expect("size"), (4, 3));
        let DecodingResult::U8(back) = dec.read_image().expect("decode") else { panic!("not u8") };
        assert_eq!(back, values);
        let georef = read_georeferencing(&p, &mut dec).expect("georeferenced");
        assert_eq!(georef, Georef { cell_size: 0.25, origin_x: -1.5, origin_y: 7.0 });
        let err = write_geotiff_u8(&p, &geo, &values[..11]).expect_err("short");
        assert!(err.to_string().contains("11 values given for a 3 x 4 grid"), "{err}");
        // the reader names what it found
        let err = read_geotiff(&p).expect_err("u8 is no DEM");
        assert!(err.to_string().contains("samples are uint8"), "{err}");
    }

    proptest::proptest! {
        #[test]
        fn lzw_round_trips_whatever_the_tiff_encoder_writes(
            input in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..6000),
            runs in proptest::collection::vec((proptest::prelude::any::<u8>(), 0usize..3000), 0..8),
        ) {
            // random bytes with long runs spliced in: literals, KwKwK codes, code-width switches, resets
            let mut data = input;
            for (i, (b, n)) in runs.into_iter().enumerate() {
                let at = (i * 977) % (data.len() + 1);
                data.splice(at..at, std::iter::repeat_n(b, n));
            }
            let mut packed = Vec::new();
            Lzw.write_to(&mut packed, &data).expect("lzw");
            proptest::prop_assert_eq!(lzw_decode(&packed, data.len()).expect("decodes"), data);
        }
    }

    /// A minimal TIFF writer in either byte order: one IFD of (tag, type, values as u64 or raw
    /// doubles), chunk data placed after the header. Enough to build big-endian fixtures, which
    /// the `tiff` encoder (native order only) cannot.
    struct HandTiff {
        big_endian: bool,
        entries: Vec<(u16, u16, Vec<u64>)>,
        chunks: Vec<Vec<u8>>,
    }

    impl HandTiff {
        fn u16b(&self, v: u16) -> [u8; 2] {
            if self.big_endian { v.to_be_bytes() } else { v.to_le_bytes() }
        }
        fn u32b(&self, v: u32) -> [u8; 4] {
            if self.big_endian { v.to_be_bytes() } else { v.to_le_bytes() }
        }
        fn f32b(&self, v: f32) -> [u8; 4] {
            self.u32b(v.to_bits())
        }
        /// type 3 SHORT, 4 LONG, 12 DOUBLE (values are f64 bits), 2 ASCII (values are bytes)
        fn value_bytes(&self, ty: u16, values: &[u64]) -> Vec<u8> {
            let mut b = Vec::new();
            for &v in values {
                match ty {
                    2 => b.push(v as u8),
                    3 => b.extend_from_slice(&self.u16b(v as u16)),
                    4 => b.extend_from_slice(&self.u32b(v as u32)),
                    12 => b.extend_from_slice(&if self.big_endian { v.to_be_bytes() } else { v.to_le_bytes() }),
                    t => panic!("type {t}"),
                }
            }
            b
        }
        fn bytes(mut self) -> Vec<u8> {
            // layout: header (8) | chunks | out-of-line values | IFD; offsets tag 273/324 = 0 placeholder
            let mut out = Vec::new();
            out.extend_from_slice(if self.big_endian { b"MM" } else { b"II" });
            out.extend_from_slice(&self.u16b(42));
            out.extend_from_slice(&[0; 4]);
            let mut offsets = Vec::new();
            for c in &self.chunks {
                offsets.push(out.len() as u64);
                out.extend_from_slice(c);
            }
            let counts: Vec<u64> = self.chunks.iter().map(|c| c.len() as u64).collect();
            let tiled = self.entries.iter().any(|e| e.0 == 322);
            let (off_tag, count_tag) = if tiled { (324, 325) } else { (273, 279) };
            self.entries.push((off_tag, 4, offsets));
            self.entries.push((count_tag, 4, counts));
            self.entries.sort_by_key(|e| e.0);
            let mut fields = Vec::new();
            for (tag, ty, values) in &self.entries {
                let data = self.value_bytes(*ty, values);
                let inline = if data.len() <= 4 {
                    let mut d = data.clone();
                    d.resize(4, 0);
                    d
                } else {
                    if out.len() % 2 == 1 {
                        out.push(0);
                    }
                    let at = out.len() as u32;
                    out.extend_from_slice(&data);
                    self.u32b(at).to_vec()
                };
                fields.push((*tag, *ty, values.len() as u32, inline));
            }
            if out.len() % 2 == 1 {
                out.push(0);
            }
            let ifd = out.len() as u32;
            out[4..8].copy_from_slice(&self.u32b(ifd));
            out.extend_from_slice(&self.u16b(fields.len() as u16));
            for (tag, ty, count, inline) in fields {
                out.extend_from_slice(&self.u16b(tag));
                out.extend_from_slice(&self.u16b(ty));
                out.extend_from_slice(&self.u32b(count));
                out.extend_from_slice(&inline);
            }
            out.extend_from_slice(&[0; 4]);
            out
        }
    }

    /// Big-endian float32 fixtures of the volcano: striped uncompressed (the `tiff` crate's path) and
    /// tiled LZW with the horizontal predictor (ours: the predictor works on big-endian words).
    fn big_endian_fixture(grid: &Grid<f32>, tiled_lzw: bool) -> Vec<u8> {
        let g = grid.geometry();
        let (w, h) = (g.cols, g.rows);
        let mut t = HandTiff { big_endian: true, entries: Vec::new(), chunks: Vec::new() };
        let base = [(256, 4, vec![w as u64]), (257, 4, vec![h as u64]), (258, 3, vec![32]), (262, 3, vec![1])];
        t.entries.extend(base);
        t.entries.push((277, 3, vec![1]));
        t.entries.push((339, 3, vec![3]));
        t.entries.push((TAG_PIXEL_SCALE, 12, [g.cell_size, g.cell_size, 0.0].map(f64::to_bits).to_vec()));
        let tie = [0.0, 0.0, 0.0, g.origin_x, g.origin_y, 0.0];
        t.entries.push((TAG_TIEPOINT, 12, tie.map(f64::to_bits).to_vec()));
        t.entries.push((TAG_GDAL_NODATA, 2, b"-9999\0".iter().map(|&b| u64::from(b)).collect()));
        if tiled_lzw {
            let tile = 32;
            t.entries.extend([(259, 3, vec![5]), (317, 3, vec![2]), (322, 3, vec![tile]), (323, 3, vec![tile])]);
            let tile = tile as usize;
            for ty in 0..h.div_ceil(tile) {
                for tx in 0..w.div_ceil(tile) {
                    let mut raw = Vec::new();
                    for r in ty * tile..(ty + 1) * tile {
                        let mut prev = 0u32;
                        for c in tx * tile..(tx + 1) * tile {
                            let v = if r < h && c < w { grid.at(r, c) } else { 0.0 };
                            raw.extend_from_slice(&t.u32b(v.to_bits().wrapping_sub(prev)));
                            prev = v.to_bits();
                        }
                    }
                    let mut packed = Vec::new();
                    Lzw.write_to(&mut packed, &raw).expect("lzw");
                    t.chunks.push(packed);
                }
            }
        } else {
            let rows_per_strip = 10;
            t.entries.extend([(259, 3, vec![1]), (278, 4, vec![rows_per_strip])]);
            for r0 in (0..h).step_by(rows_per_strip as usize) {
                let mut raw = Vec::new();
                for r in r0..(r0 + rows_per_strip as usize).min(h) {
                    for c in 0..w {
                        raw.extend_from_slice(&t.f32b(grid.at(r, c)));
                    }
                }
                t.chunks.push(raw);
            }
        }
        t.bytes()
    }

    #[test]
    fn unsupported_compressions_are_named() {
        let dir = TempDir::new("zstd");
        let mut t = HandTiff { big_endian: false, entries: Vec::new(), chunks: vec![vec![0; 16]] };
        let tags = [(256, 3, 2), (257, 3, 2), (258, 3, 32), (259, 3, 50000), (262, 3, 1), (277, 3, 1), (339, 3, 3)];
        t.entries.extend(tags.map(|(tag, ty, v)| (tag, ty, vec![v])));
        t.entries.push((278, 3, vec![2]));
        t.entries.push((TAG_PIXEL_SCALE, 12, [1.0f64, 1.0, 0.0].map(f64::to_bits).to_vec()));
        t.entries.push((TAG_TIEPOINT, 12, [0.0f64, 0.0, 0.0, 0.0, 2.0, 0.0].map(f64::to_bits).to_vec()));
        let p = dir.join("zstd.tif");
        std::fs::write(&p, t.bytes()).expect("write");
        let err = read_geotiff(&p).expect_err("zstd");
        assert!(err.to_string().contains("compression ZSTD (code 50000) is not supported"), "{err}");
    }

    #[test]
    fn big_endian_files_decode_exactly() {
        let dir = TempDir::new("big_endian");
        let mut v = volcano();
        v.set(10, 10, -9999.0);
        for tiled_lzw in [false, true] {
            let p = dir.join(if tiled_lzw { "be_tiled_lzw.tif" } else { "be_strips.tif" });
            std::fs::write(&p, big_endian_fixture(&v, tiled_lzw)).expect("write");
            let r = read_geotiff(&p).expect("big-endian reads");
            assert_eq!(r.geometry(), v.geometry());
            assert!(r.at(10, 10).is_nan(), "nodata");
            let mut expected = v.data().to_vec();
            expected[10 * v.cols() + 10] = f32::NAN;
            assert!(bits_equal(r.data(), &expected), "tiled_lzw = {tiled_lzw}");
        }
    }
}
