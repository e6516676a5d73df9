//! Tiled LZW decoding: a workaround for a `tiff` crate bug, **to be deleted** once a `tiff`
//! release decodes partial LZW edge tiles.
//!
//! `tiff` 0.11.3 (the newest release at the time of writing) fails on some partial edge tiles of
//! tiled LZW images with "no lzw end code found" (image-rs/image-tiff#395, still open; the LZW
//! reader changes after 0.11.3 are unreleased). Until a fixed release is out, tiled LZW float32
//! images are decoded here: a small TIFF LZW decoder (checked against the crate's encoder in the
//! tests) and the horizontal / floating-point predictors. Deleting this module means routing
//! tiled LZW through the crate like every other layout in [`super::read`]; the tests of
//! [`super`] that decode tiled LZW (`tiled_layouts_with_partial_edge_tiles_decode_exactly`,
//! `big_endian_files_decode_exactly`) prove the upgrade.

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use crate::engine::terrain::{TerrainError, try_filled};

/// The geometry and coding of a tiled image.
#[derive(Debug)]
pub(super) struct TileLayout {
    /// image width, samples
    pub(super) width: usize,
    /// image height, samples
    pub(super) height: usize,
    /// tile width, samples
    pub(super) tile_w: usize,
    /// tile height, samples
    pub(super) tile_h: usize,
    /// TIFF predictor: 1 none, 2 horizontal, 3 floating point
    pub(super) predictor: u16,
    /// the file's byte order is big-endian ("MM")
    pub(super) big_endian: bool,
    /// the largest decoded tile accepted, bytes
    pub(super) max_tile_bytes: usize,
}

/// Decodes a tiled LZW float32 image (any predictor) into row-major samples; the tiles are at
/// `offsets` (`counts` bytes each, already checked to lie inside the file) in `file`.
pub(super) fn read_tiled_lzw<R: Read + Seek>(
    path: &Path,
    file: &mut R,
    l: &TileLayout,
    offsets: &[u64],
    counts: &[u64],
) -> Result<Vec<f32>, TerrainError> {
    if !matches!(l.predictor, 1..=3) {
        return Err(TerrainError::format(path, format!("unknown TIFF predictor {}", l.predictor)));
    }
    let tile_bytes =
        l.tile_w
            .checked_mul(l.tile_h)
            .and_then(|n| n.checked_mul(4))
            .filter(|&n| n <= l.max_tile_bytes)
            .ok_or_else(|| TerrainError::format(path, format!("tiles of {} x {} are too large", l.tile_w, l.tile_h)))?;
    let across = l.width.div_ceil(l.tile_w);
    let tiles = across * l.height.div_ceil(l.tile_h);
    if tiles > offsets.len() || tiles > counts.len() {
        return Err(TerrainError::format(
            path,
            format!("{} x {} tiles need {tiles} tile offsets, the file lists {}", l.tile_w, l.tile_h, offsets.len()),
        ));
    }
    let mut out = try_filled(path, l.width * l.height, 0.0f32)?;
    let mut packed = Vec::new();
    let mut row = vec![0.0f32; l.tile_w];
    for t in 0..tiles {
        let (off, count) = (offsets[t], counts[t]);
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
            unpredict_row(raw, &mut row, l.predictor, l.big_endian);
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
pub(super) fn lzw_decode(input: &[u8], expected: usize) -> Result<Vec<u8>, String> {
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
    // the output grows as codes arrive: a stream can only be as long as its codes make it
    let mut out: Vec<u8> = Vec::with_capacity(expected.min(input.len().saturating_mul(8)));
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

#[cfg(test)]
mod tests {
    use tiff::encoder::compression::{CompressionAlgorithm, Lzw};

    use super::*;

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
}
