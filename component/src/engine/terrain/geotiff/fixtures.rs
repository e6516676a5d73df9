//! Test fixtures: GeoTIFFs written through the `tiff` encoder or by hand (big-endian, odd tags).

use std::fs::File;
use std::path::{Path, PathBuf};

use tiff::encoder::compression::{CompressionAlgorithm, Deflate, Lzw};
use tiff::encoder::{Compression, TiffEncoder, colortype};
use tiff::tags::Tag;

use super::{TAG_GDAL_NODATA, TAG_GEOKEYS, TAG_PIXEL_SCALE, TAG_TIEPOINT, TAG_TRANSFORMATION};
use crate::engine::grid::{Grid, GridGeometry};
use crate::engine::terrain::raw::read_raw_f32;

pub(super) fn data_dir() -> PathBuf {
    crate::test_data::dir()
}

/// A per-test temporary directory, removed on drop.
pub(super) struct TempDir(PathBuf);
impl TempDir {
    pub(super) fn new(name: &str) -> Self {
        let p = std::env::temp_dir().join(format!("covrank-geotiff-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&p).expect("temp dir");
        TempDir(p)
    }
    pub(super) fn join(&self, f: &str) -> PathBuf {
        self.0.join(f)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        std::fs::remove_dir_all(&self.0).ok();
    }
}

pub(super) fn bits_equal(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
}

pub(super) fn volcano() -> Grid<f32> {
    read_raw_f32(&data_dir().join("volcano_maungawhau_10m.f32")).expect("volcano .f32")
}

/// Georeferencing tags as a test fixture wants them.
#[derive(Clone, Copy)]
pub(super) enum Georef2 {
    ScaleTie { sx: f64, sy: f64, x: f64, y: f64 },
    Transform([f64; 16]),
    None,
}

pub(super) fn scale_tie(g: &GridGeometry) -> Georef2 {
    Georef2::ScaleTie { sx: g.cell_size, sy: g.cell_size, x: g.origin_x, y: g.origin_y }
}

pub(super) fn write_fixture_tags<W: std::io::Write + std::io::Seek, K: tiff::encoder::TiffKind>(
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
pub(super) fn write_striped(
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
pub(super) fn write_tiled(path: &Path, grid: &Grid<f32>, method: u16, tile: u32, predictor: u16) {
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
pub(super) fn predict_row(row: &[f32], predictor: u16) -> Vec<u8> {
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

/// A minimal TIFF writer in either byte order: one IFD of (tag, type, values as u64 or raw
/// doubles), chunk data placed after the header. Enough to build big-endian fixtures, which
/// the `tiff` encoder (native order only) cannot.
pub(super) struct HandTiff {
    pub(super) big_endian: bool,
    pub(super) entries: Vec<(u16, u16, Vec<u64>)>,
    pub(super) chunks: Vec<Vec<u8>>,
}

impl HandTiff {
    pub(super) fn u16b(&self, v: u16) -> [u8; 2] {
        if self.big_endian { v.to_be_bytes() } else { v.to_le_bytes() }
    }
    pub(super) fn u32b(&self, v: u32) -> [u8; 4] {
        if self.big_endian { v.to_be_bytes() } else { v.to_le_bytes() }
    }
    pub(super) fn f32b(&self, v: f32) -> [u8; 4] {
        self.u32b(v.to_bits())
    }
    /// type 3 SHORT, 4 LONG, 12 DOUBLE (values are f64 bits), 2 ASCII (values are bytes)
    pub(super) fn value_bytes(&self, ty: u16, values: &[u64]) -> Vec<u8> {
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
    pub(super) fn bytes(mut self) -> Vec<u8> {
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
pub(super) fn big_endian_fixture(grid: &Grid<f32>, tiled_lzw: bool) -> Vec<u8> {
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
