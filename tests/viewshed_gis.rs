//! `covrank viewshed` as a GIS user reads it: output values and nodata as `gdal_viewshed`'s
//! options set them, the DEM's CRS and geotransform kept in the GeoTIFF (checked with GDAL when
//! its Python bindings are installed), and curvature with refraction equal to R3 run on heights
//! lowered by d^2 (1 - k) / 2R.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{TempDir, covrank, data};

use covrank_component::engine::grid::{Grid, GridGeometry};
use covrank_component::engine::math::Point2;
use covrank_component::engine::terrain::geotiff::{WriteOptions, write_geotiff_f32_opts};
use covrank_component::engine::terrain::{GeoTiffCrs, read_raw_f32};
use covrank_component::engine::visibility::{ProductionViewshed, ReferenceR3, SightOrigin, Viewshed, ViewshedRequest};

/// Runs `covrank viewshed --dem dem --out out extra...`, which must succeed; returns `out`'s bytes.
fn viewshed(dem: &Path, out: &Path, extra: &[&str]) -> Vec<u8> {
    let mut args = vec!["viewshed", "--dem", path(dem), "--out", path(out)];
    args.extend(extra);
    let run = covrank(&args);
    assert!(run.status.success(), "{args:?}: {}", String::from_utf8_lossy(&run.stderr));
    std::fs::read(out).expect("output written")
}

fn path(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn volcano() -> Grid<f32> {
    read_raw_f32(&data("volcano_maungawhau_10m.f32")).expect("volcano reads")
}

/// The volcano with a few unknown cells (two blocks, away from the observers used here).
fn volcano_with_holes() -> Grid<f32> {
    let mut v = volcano();
    for (r, c) in (5..9).flat_map(|r| (40..46).map(move |c| (r, c))).chain((70..80).map(|r| (r, 3))) {
        v.set(r, c, f32::NAN);
    }
    v
}

/// Writes `grid` as a raw `.f32` + `.json` DEM named `stem` in `dir`; returns the `.f32` path.
fn write_raw(dir: &TempDir, stem: &str, grid: &Grid<f32>) -> PathBuf {
    let g = grid.geometry();
    let p = dir.join(&format!("{stem}.f32"));
    let bytes: Vec<u8> = grid.data().iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(&p, bytes).expect("write");
    let sidecar = format!(
        r#"{{"rows": {}, "cols": {}, "cell_size": {}, "x_origin_top_left_corner": {}, "y_origin_top_left_corner": {}}}"#,
        g.rows, g.cols, g.cell_size, g.origin_x, g.origin_y
    );
    std::fs::write(p.with_extension("json"), sidecar).expect("write");
    p
}

/// Visibility codes (0 hidden, 1 visible, 2 beyond) of `terrain` from an observer standing at
/// (x, y) of `ground` (the terrain before any lowering).
fn codes(
    v: &mut dyn Viewshed,
    ground: &Grid<f32>,
    terrain: &Grid<f32>,
    at: (f64, f64),
    height: f64,
    range_m: f64,
) -> Vec<u8> {
    let origin = SightOrigin::standing_at(ground, &Point2::new(at.0, at.1), height).expect("observer");
    let req = ViewshedRequest {
        origin,
        target_height: 0.0,
        max_distance_cells: range_m / terrain.geometry().cell_size,
        window: terrain.geometry().full_window(),
    };
    let mut out = vec![0u8; terrain.geometry().len()];
    v.compute(terrain, &req, &mut out).expect("valid request");
    out
}

/// `terrain` with every height lowered by d^2 (1 - k) / 2R, d the horizontal distance of the
/// cell centre from (x, y): the definition of GRASS r.viewshed and GDAL gdal_viewshed -cc.
fn lowered(terrain: &Grid<f32>, at: (f64, f64), radius: f64, k: f64) -> Grid<f32> {
    let g = *terrain.geometry();
    let mut out = terrain.clone();
    for r in 0..g.rows {
        for c in 0..g.cols {
            let x = g.origin_x + (c as f64 + 0.5) * g.cell_size;
            let y = g.origin_y - (r as f64 + 0.5) * g.cell_size;
            let d2 = (x - at.0).powi(2) + (y - at.1).powi(2);
            let z = f64::from(terrain.at(r, c)) - d2 * (1.0 - k) / (2.0 * radius);
            out.set(r, c, z as f32);
        }
    }
    out
}

#[test]
fn output_values_and_nodata_follow_the_options() {
    let dir = TempDir::new("viewshed-gis-values");
    let holes = volcano_with_holes();
    let dem = write_raw(&dir, "holes", &holes);
    let want = codes(&mut ProductionViewshed::new(), &holes, &holes, (305.0, 195.0), 1.5, 300.0);
    let map = |vis: u8, hid: u8, oor: u8, nodata: u8| -> Vec<u8> {
        want.iter()
            .zip(holes.data())
            .map(|(&c, z)| match c {
                _ if z.is_nan() => nodata,
                1 => vis,
                2 => oor,
                _ => hid,
            })
            .collect()
    };
    let base = ["--x", "305", "--y", "195", "--max-distance", "300"];
    let got = viewshed(&dem, &dir.join("d.u8"), &base);
    assert_eq!(got, map(1, 0, 2, 255), "defaults: 1 visible, 0 hidden, 2 beyond, 255 nodata");
    assert_eq!(got.iter().filter(|&&v| v == 255).count(), 24 + 10, "every unknown cell is nodata");
    let mut args = base.to_vec();
    args.extend(["--visible-value", "10", "--hidden-value", "20", "--out-of-range-value", "20", "--nodata", "0"]);
    assert_eq!(viewshed(&dem, &dir.join("o.u8"), &args), map(10, 20, 20, 0));
    // the GeoTIFF holds the same values and tags the nodata
    let tif = dir.join("o.tif");
    viewshed(&dem, &tif, &args);
    let mut dec = tiff::decoder::Decoder::new(std::fs::File::open(&tif).expect("open")).expect("a TIFF");
    let tiff::decoder::DecodingResult::U8(values) = dec.read_image().expect("pixels") else { panic!("not u8") };
    assert_eq!(values, map(10, 20, 20, 0));
    let nodata = dec.get_tag_ascii_string(tiff::tags::Tag::Unknown(42113)).expect("GDAL_NODATA");
    assert_eq!(nodata.trim_end_matches('\0'), "0");
}

/// (GeoKeyDirectory, pixel scale, tie point) of a GeoTIFF.
fn georef_tags(p: &Path) -> (Option<Vec<u16>>, Vec<f64>, Vec<f64>) {
    let mut dec = tiff::decoder::Decoder::new(std::fs::File::open(p).expect("open")).expect("a TIFF");
    let keys = dec.find_tag(tiff::tags::Tag::Unknown(34735)).expect("tags").map(|v| v.into_u16_vec().expect("u16"));
    let scale = dec.get_tag_f64_vec(tiff::tags::Tag::Unknown(33550)).expect("ModelPixelScale");
    let tie = dec.get_tag_f64_vec(tiff::tags::Tag::Unknown(33922)).expect("ModelTiepoint");
    (keys, scale, tie)
}

#[test]
fn the_geotiff_keeps_the_dem_crs_and_geotransform() {
    let dir = TempDir::new("viewshed-gis-crs");
    // the volcano (Maungawhau, Auckland) in NZGD2000 / New Zealand Transverse Mercator, EPSG 2193
    let mut v = volcano_with_holes();
    let geo = GridGeometry::new(v.rows(), v.cols(), 10.0, 1_757_000.0, 5_917_870.0).expect("geometry");
    v = Grid::from_vec(geo, v.into_vec()).expect("grid");
    let dem = dir.join("nztm.tif");
    let options = WriteOptions { crs: GeoTiffCrs::projected_epsg(2193), ..WriteOptions::default() };
    write_geotiff_f32_opts(&dem, &v, &options).expect("write");
    let out = dir.join("vs.tif");
    viewshed(&dem, &out, &["--x", "1757305", "--y", "5917065"]);
    let (dem_keys, dem_scale, dem_tie) = georef_tags(&dem);
    let (keys, scale, tie) = georef_tags(&out);
    assert!(dem_keys.is_some());
    assert_eq!(keys, dem_keys, "the GeoKeys are copied");
    assert_eq!((scale, tie), (dem_scale, dem_tie), "the grid lies where the DEM lies");
    let keys = keys.expect("geokeys");
    assert!(keys.chunks_exact(4).any(|k| k == [3072, 0, 1, 2193]), "ProjectedCSTypeGeoKey 2193: {keys:?}");
    // a DEM without a CRS gives a viewshed without one
    let out = dir.join("local.tif");
    viewshed(&data("volcano_maungawhau_10m.tif"), &out, &["--x", "305", "--y", "195"]);
    assert_eq!(georef_tags(&out).0, None);
}

/// Runs a Python program with GDAL's bindings (`python3` on the PATH, else the system's
/// `/usr/bin/python3`, where apt's `python3-gdal` installs them); None (and a printed note) when
/// neither has them.
fn gdal_python(program: &str) -> Option<String> {
    let has_gdal = |python: &&&str| {
        Command::new(python).args(["-c", "from osgeo import gdal"]).output().is_ok_and(|o| o.status.success())
    };
    let Some(python) = ["python3", "/usr/bin/python3"].iter().find(has_gdal) else {
        eprintln!("skipped: no python3 with osgeo (GDAL) is installed (apt-get install python3-gdal)");
        return None;
    };
    let out = Command::new(python).args(["-c", program]).output().expect("python3 runs");
    assert!(out.status.success(), "python: {}", String::from_utf8_lossy(&out.stderr));
    Some(String::from_utf8(out.stdout).expect("utf-8"))
}

#[test]
fn gdal_reads_the_viewshed_with_the_dem_crs_geotransform_and_nodata() {
    let dir = TempDir::new("viewshed-gis-gdal");
    let holes = volcano_with_holes();
    let local = dir.join("local.tif");
    covrank_component::engine::terrain::write_geotiff_f32(&local, &holes).expect("write");
    // GDAL gives the DEM a CRS and a geotransform of its own (UTM 60S, corner at 300 000, 5 920 000)
    let dem = dir.join("utm.tif");
    let made = gdal_python(&format!(
        "from osgeo import gdal\n\
         gdal.UseExceptions()\n\
         gdal.Translate({:?}, {:?}, outputSRS='EPSG:32760', outputBounds=[300000, 5920000, 300610, 5919130])\n\
         print('ok')",
        path(&dem),
        path(&local)
    ));
    if made.is_none() {
        return;
    }
    let out = dir.join("vs.tif");
    viewshed(&dem, &out, &["--x", "300305", "--y", "5919325", "--max-distance", "300"]);
    let report = gdal_python(&format!(
        "from osgeo import gdal, osr\n\
         gdal.UseExceptions()\n\
         dem, vs = gdal.Open({:?}), gdal.Open({:?})\n\
         a, b = osr.SpatialReference(wkt=dem.GetProjection()), osr.SpatialReference(wkt=vs.GetProjection())\n\
         print('same_crs', bool(a.IsSame(b)))\n\
         print('epsg', b.GetAuthorityCode(None))\n\
         print('geotransform', *vs.GetGeoTransform())\n\
         print('dem_geotransform', *dem.GetGeoTransform())\n\
         band = vs.GetRasterBand(1)\n\
         print('nodata', band.GetNoDataValue())\n\
         print('size', vs.RasterXSize, vs.RasterYSize, gdal.GetDataTypeName(band.DataType))\n\
         data = band.ReadRaster()\n\
         print('counts', data.count(0), data.count(1), data.count(2), data.count(255))",
        path(&dem),
        path(&out)
    ))
    .expect("osgeo was there a moment ago");
    let line = |key: &str| -> String {
        let l = report.lines().find(|l| l.starts_with(&format!("{key} "))).unwrap_or_else(|| panic!("{key}: {report}"));
        l[key.len() + 1..].to_string()
    };
    assert_eq!(line("same_crs"), "True", "{report}");
    assert_eq!(line("epsg"), "32760", "{report}");
    assert_eq!(line("geotransform"), line("dem_geotransform"), "{report}");
    assert_eq!(line("geotransform"), "300000.0 10.0 0.0 5920000.0 0.0 -10.0", "{report}");
    assert_eq!(line("nodata"), "255.0", "{report}");
    assert_eq!(line("size"), "61 87 Byte", "{report}");
    let counts: Vec<usize> = line("counts").split(' ').map(|n| n.parse().expect("count")).collect();
    assert_eq!(counts[3], 24 + 10, "the unknown cells are nodata: {report}");
    assert!(counts[0] > 0 && counts[1] > 0 && counts[2] > 0, "{report}");
    assert_eq!(counts.iter().sum::<usize>(), 61 * 87);
}

#[test]
fn curvature_equals_r3_on_heights_lowered_by_the_formula() {
    let dir = TempDir::new("viewshed-gis-curvature");
    let v = volcano();
    let dem = data("volcano_maungawhau_10m.f32");
    let at = (305.0, 195.0);
    // a small body so the 870 m site bends visibly: R 20 km, k 0.25
    let (radius, k) = (20_000.0, 0.25);
    let low = lowered(&v, at, radius, k);
    let curved = ["--x", "305", "--y", "195", "--body-radius", "20000", "--refraction", "0.25"];
    let mut reference = curved.to_vec();
    reference.push("--reference");
    let got = viewshed(&dem, &dir.join("r3.u8"), &reference);
    let want = codes(&mut ReferenceR3::new(), &v, &low, at, 1.5, f64::INFINITY);
    assert_eq!(got, want, "--reference with curvature is R3 on the lowered heights");
    let flat = codes(&mut ReferenceR3::new(), &v, &v, at, 1.5, f64::INFINITY);
    let hidden = |c: &[u8]| c.iter().filter(|&&x| x == 0).count();
    assert!(hidden(&want) > hidden(&flat), "curvature hides cells ({} vs {})", hidden(&want), hidden(&flat));
    // the production sweep runs on the same lowered heights
    let got = viewshed(&dem, &dir.join("sweep.u8"), &curved);
    assert_eq!(got, codes(&mut ProductionViewshed::new(), &v, &low, at, 1.5, f64::INFINITY));
    // GDAL's coefficient is 1 - k
    let cc = ["--x", "305", "--y", "195", "--body-radius", "20000", "--curvature-coefficient", "0.75"];
    assert_eq!(viewshed(&dem, &dir.join("cc.u8"), &cc), got);
    // the bodies: their radius, Earth with GDAL's 0.85714, Mars and the Moon without refraction
    for (body, explicit) in [
        ("earth", ["--body-radius", "6378137", "--curvature-coefficient", "0.85714"]),
        ("mars", ["--body-radius", "3389500", "--refraction", "0"]),
        ("moon", ["--body-radius", "1737400", "--refraction", "0"]),
    ] {
        let by_name = viewshed(&dem, &dir.join("b.u8"), &["--x", "305", "--y", "195", "--body", body]);
        let mut args = vec!["--x", "305", "--y", "195"];
        args.extend(explicit);
        assert_eq!(by_name, viewshed(&dem, &dir.join("e.u8"), &args), "{body}");
    }
}

#[test]
fn a_flat_plain_on_a_small_body_ends_at_its_horizon() {
    // 2 m above a level plain on a sphere of 100 km without refraction: the horizon of a point on
    // the ground is sqrt(2 R h) = 632 m away
    let dir = TempDir::new("viewshed-gis-horizon");
    let g = GridGeometry::new(201, 201, 10.0, 0.0, 2010.0).expect("geometry");
    let dem = write_raw(&dir, "plain", &Grid::filled(g, 0.0f32));
    let flat = viewshed(&dem, &dir.join("flat.u8"), &["--x", "1005", "--y", "1005", "--height", "2"]);
    assert!(flat.iter().all(|&c| c == 1), "a flat plain is all visible");
    let args = ["--x", "1005", "--y", "1005", "--height", "2", "--body-radius", "100000"];
    let curved = viewshed(&dem, &dir.join("curved.u8"), &args);
    let horizon = (2.0f64 * 100_000.0 * 2.0).sqrt();
    let (mut near, mut far) = (0, 0);
    for r in 0..g.rows {
        for c in 0..g.cols {
            let p = g.cell_center(r, c);
            let d = (p.x - 1005.0).hypot(p.y - 1005.0);
            let code = curved[g.index(r, c)];
            if d < 0.9 * horizon {
                assert_eq!(code, 1, "({r}, {c}) {d:.0} m away is before the horizon");
                near += 1;
            } else if d > 1.1 * horizon {
                assert_eq!(code, 0, "({r}, {c}) {d:.0} m away is beyond the horizon");
                far += 1;
            }
        }
    }
    assert!(near > 1000 && far > 1000, "{near} near, {far} far");
}

#[test]
fn bad_gis_options_are_refused_with_a_message() {
    let dir = TempDir::new("viewshed-gis-bad");
    let dem = data("volcano_maungawhau_10m.f32");
    let out = dir.join("v.u8");
    let cases: [(&[&str], &str); 7] = [
        (&["--visible-value", "255"], "--nodata 255 equals --visible-value 255"),
        (&["--hidden-value", "7", "--nodata", "7"], "--nodata 7 equals --hidden-value 7"),
        (&["--refraction", "0.1"], "need --body or --body-radius"),
        (&["--body-radius", "0"], "the body radius 0 must be a finite number of metres > 0"),
        (&["--body", "earth", "--refraction", "1.5"], "the refraction coefficient 1.5 must be a number in -1 ..= 1"),
        (&["--body", "venus"], "possible values: earth, mars, moon"),
        (&["--body", "mars", "--refraction", "0", "--curvature-coefficient", "1"], "cannot be used with"),
    ];
    for (extra, message) in cases {
        let mut args = vec!["viewshed", "--dem", path(&dem), "--x", "305", "--y", "195", "--out", path(&out)];
        args.extend(extra);
        let run = covrank(&args);
        let stderr = String::from_utf8_lossy(&run.stderr);
        // clap's own refusals (an unknown value, conflicting options) keep clap's usage exit code
        let usage = message.contains("possible") || message.contains("cannot");
        assert!(!run.status.success() && (usage || run.status.code() == Some(1)), "{args:?}: {stderr}");
        assert!(stderr.contains(message), "{args:?}: expected {message:?} in {stderr}");
        assert!(!out.exists(), "{args:?}: nothing written");
    }
}
