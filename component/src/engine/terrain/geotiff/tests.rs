//! The reader's and writers' tests: every layout decoded bit-exactly, every refusal named.

use std::fs::File;

use tiff::decoder::{Decoder, DecodingResult};
use tiff::encoder::{Compression, DeflateLevel, TiffEncoder, colortype};
use tiff::tags::Tag;

use super::fixtures::*;
use super::georef::{Georef, read_georeferencing};
use super::*;
use crate::engine::grid::{Grid, GridGeometry};
use crate::engine::terrain::DemLimits;
use crate::engine::terrain::TerrainError;
use crate::engine::terrain::raw::read_raw_f32;
use tiff::encoder::compression::{CompressionAlgorithm, Deflate};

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

/// A hand-made float32 GeoTIFF claiming `width` x `height` samples in the given chunks
/// (`tile`: tile size, else one strip), compression `method`.
fn claiming(width: u64, height: u64, method: u64, tile: Option<u64>, chunks: Vec<Vec<u8>>) -> Vec<u8> {
    let mut t = HandTiff { big_endian: false, entries: Vec::new(), chunks };
    let tags =
        [(256, 4, width), (257, 4, height), (258, 3, 32), (259, 3, method), (262, 3, 1), (277, 3, 1), (339, 3, 3)];
    t.entries.extend(tags.map(|(tag, ty, v)| (tag, ty, vec![v])));
    match tile {
        Some(s) => t.entries.extend([(322, 4, vec![s]), (323, 4, vec![s])]),
        None => t.entries.push((278, 4, vec![height])),
    }
    t.entries.push((TAG_PIXEL_SCALE, 12, [1.0f64, 1.0, 0.0].map(f64::to_bits).to_vec()));
    t.entries.push((TAG_TIEPOINT, 12, [0.0f64, 0.0, 0.0, 0.0, 2.0, 0.0].map(f64::to_bits).to_vec()));
    t.bytes()
}

/// DEFLATE of `n` zero bytes.
fn deflated_zeros(n: usize) -> Vec<u8> {
    let mut packed = Vec::new();
    Deflate::default().write_to(&mut packed, &vec![0u8; n]).expect("deflate");
    packed
}

#[test]
fn size_claims_beyond_the_limit_or_the_data_are_refused_before_allocating() {
    let limits = DemLimits::default();
    // a few hundred bytes claiming 46 000 x 46 000 cells (8.5 GB of samples)
    let bytes = claiming(46_000, 46_000, 1, None, vec![vec![0; 4]]);
    assert!(bytes.len() < 400, "{} bytes", bytes.len());
    let err = read_geotiff_bytes(&bytes, &limits).expect_err("46 000^2");
    assert!(err.to_string().contains("claims 46000 x 46000 cells, more than the limit of 268435456"), "{err}");
    // within the cell limit, but more than its compressed bytes can decode to
    let bytes = claiming(16_000, 16_000, 8, None, vec![deflated_zeros(64)]);
    let err = read_geotiff_bytes(&bytes, &limits).expect_err("16 000^2 from a few bytes");
    assert!(err.to_string().contains("decode to at most"), "{err}");
    let bytes = claiming(16_000, 16_000, 5, Some(16_000), vec![vec![0; 64]]);
    let err = read_geotiff_bytes(&bytes, &limits).expect_err("LZW");
    assert!(err.to_string().contains("of LZW (code 5) data decode to at most"), "{err}");
    // a small limit refuses what the default accepts
    let v = super::fixtures::volcano();
    let dir = TempDir::new("limits");
    let p = dir.join("v.tif");
    write_geotiff_f32(&p, &v).expect("write");
    let small = DemLimits { max_cells: 1000 };
    let err = read_geotiff_with(&p, &small).expect_err("87 x 61 > 1000");
    assert!(err.to_string().contains("claims 87 x 61 cells, more than the limit of 1000"), "{err}");
    assert!(read_geotiff_with(&p, &DemLimits { max_cells: 87 * 61 }).is_ok());
}

#[test]
fn chunks_that_decode_beyond_the_limit_are_refused() {
    // a 4 x 4 image in one 32 768^2 tile (4 GiB decoded): DEFLATE through the tiff crate, LZW ours
    let limits = DemLimits::default();
    for method in [8, 5] {
        let bytes = claiming(4, 4, method, Some(32_768), vec![deflated_zeros(4096)]);
        let err = read_geotiff_bytes(&bytes, &limits).expect_err("giant tile");
        let msg = err.to_string();
        assert!(msg.contains("has tiles of 32768 x 32768 samples, more than the limit"), "compression {method}: {msg}");
    }
}
