//! `covrank viewshed` run as a separate process on the volcano DEM of `tests/data`: the files it writes
//! equal an in-process computation, and bad input fails with a message.

mod common;

use std::path::Path;

use covrank_component::engine::grid::Grid;
use covrank_component::engine::math::Point2;
use covrank_component::engine::terrain::read_raw_f32;
use covrank_component::engine::visibility::{ProductionViewshed, ReferenceR3, SightOrigin, Viewshed, ViewshedRequest};

use common::{TempDir, covrank, data};

fn volcano() -> Grid<f32> {
    read_raw_f32(&data("volcano_maungawhau_10m.f32")).expect("volcano reads")
}

/// The viewshed of the whole volcano computed in this process.
fn expected(v: &mut dyn Viewshed, x: f64, y: f64, height: f64, max_distance_m: f64) -> Vec<u8> {
    let t = volcano();
    let origin = SightOrigin::standing_at(&t, &Point2::new(x, y), height).expect("observer");
    let req = ViewshedRequest {
        origin,
        target_height: 0.0,
        max_distance_cells: max_distance_m / t.geometry().cell_size,
        window: t.geometry().full_window(),
    };
    let mut out = vec![0u8; t.geometry().len()];
    v.compute(&t, &req, &mut out).expect("valid request");
    out
}

#[test]
fn raw_output_equals_the_in_process_viewshed() {
    let dir = TempDir::new("viewshed-raw");
    for (dem, x, y, extra, reference) in [
        ("volcano_maungawhau_10m.f32", "275", "295", vec![], false),
        ("volcano_maungawhau_10m.tif", "305", "195", vec!["--height", "2.5"], false),
        ("volcano_maungawhau_10m.tif", "105", "665", vec!["--max-distance", "200"], true),
    ] {
        let out = dir.join("v.u8");
        let dem_path = data(dem);
        let mut args = vec!["viewshed", "--dem", dem_path.to_str().expect("utf-8"), "--x", x, "--y", y];
        args.extend(&extra);
        if reference {
            args.push("--reference");
        }
        args.extend(["--out", out.to_str().expect("utf-8")]);
        let run = covrank(&args);
        assert!(run.status.success(), "{args:?}: {}", String::from_utf8_lossy(&run.stderr));
        let written = std::fs::read(&out).expect("output written");
        let height = if extra.contains(&"--height") { 2.5 } else { 1.5 };
        let range = if extra.contains(&"--max-distance") { 200.0 } else { f64::INFINITY };
        let (xf, yf) = (x.parse().expect("x"), y.parse().expect("y"));
        let want = if reference {
            expected(&mut ReferenceR3::new(), xf, yf, height, range)
        } else {
            expected(&mut ProductionViewshed::new(), xf, yf, height, range)
        };
        assert_eq!(written, want, "{args:?}");
        if range.is_finite() {
            assert!(written.contains(&2) && written.contains(&1));
        }
    }
}

#[test]
fn geotiff_and_png_outputs_are_written() {
    let dir = TempDir::new("viewshed-tif-png");
    let dem = data("volcano_maungawhau_10m.tif");
    let dem = dem.to_str().expect("utf-8");
    let tif = dir.join("v.tif");
    let run = covrank(&["viewshed", "--dem", dem, "--x", "275", "--y", "295", "--out", tif.to_str().expect("utf-8")]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    // decode the GeoTIFF: 61 x 87 u8, the same codes as the raw output
    let file = std::fs::File::open(&tif).expect("tif written");
    let mut dec = tiff::decoder::Decoder::new(std::io::BufReader::new(file)).expect("a TIFF");
    assert_eq!(dec.dimensions().expect("dimensions"), (61, 87));
    let tiff::decoder::DecodingResult::U8(codes) = dec.read_image().expect("pixels") else {
        panic!("the viewshed GeoTIFF is not u8");
    };
    assert_eq!(codes, expected(&mut ProductionViewshed::new(), 275.0, 295.0, 1.5, f64::INFINITY));

    let png_path = dir.join("v.png");
    let run =
        covrank(&["viewshed", "--dem", dem, "--x", "275", "--y", "295", "--out", png_path.to_str().expect("utf-8")]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let file = std::fs::File::open(&png_path).expect("png written");
    let dec = png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = dec.read_info().expect("a PNG");
    let mut rgb = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut rgb).expect("pixels");
    // the map's cells are square blocks of whole pixels, laid out as the picture module says
    let geometry = *volcano().geometry();
    let layout = covrank_host_example::viewshed_picture::layout(&geometry);
    assert_eq!((info.width, info.height), layout.size);
    // visible cells read warm (amber over the relief), hidden ones cool (indigo)
    let codes = expected(&mut ProductionViewshed::new(), 275.0, 295.0, 1.5, f64::INFINITY);
    let (mut agree, mut n) = (0, 0);
    for r in 10..geometry.rows - 10 {
        for c in 10..geometry.cols - 10 {
            let p = layout.pixels_per_cell;
            let (x, y) = (layout.plot_origin.0 + c as u32 * p + p / 2, layout.plot_origin.1 + r as u32 * p + p / 2);
            let i = 3 * (y * info.width + x) as usize;
            let (red, blue) = (rgb[i], rgb[i + 2]);
            let warm = red > blue;
            n += 1;
            agree += usize::from(warm == (codes[r * geometry.cols + c] == 1));
        }
    }
    // all but the few cells under the observer's marker
    assert!(agree + 6 >= n, "{agree} of {n} cells in the colour of their class");
}

#[test]
fn bad_input_fails_with_a_message() {
    let dir = TempDir::new("viewshed-bad");
    let dem = data("volcano_maungawhau_10m.f32");
    let dem = dem.to_str().expect("utf-8");
    let out = dir.join("v.u8");
    let out = out.to_str().expect("utf-8");
    let cases: [(&[&str], &str); 8] = [
        (&["--x", "2750", "--y", "295"], "outside the terrain grid"),
        (&["--x", "-5", "--y", "295"], "outside the terrain grid"),
        (&["--x", "NaN", "--y", "295"], "not a finite map point"),
        (&["--x", "275", "--y", "295", "--height", "-1"], "must be a finite number >= 0"),
        (&["--x", "275", "--y", "295", "--target-height", "-1"], "--target-height"),
        (&["--x", "275", "--y", "295", "--max-distance", "-3"], "--max-distance"),
        (&["--x", "275", "--y", "295", "--max-distance", "NaN"], "--max-distance"),
        (&["--x", "abc", "--y", "295"], "invalid value"),
    ];
    for (extra, message) in cases {
        let mut args = vec!["viewshed", "--dem", dem, "--out", out];
        args.extend(extra);
        let run = covrank(&args);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{args:?} succeeded");
        assert!(stderr.contains(message), "{args:?}: expected {message:?} in {stderr}");
        assert!(!Path::new(out).exists(), "{args:?} wrote an output");
    }
    // an unknown output format is refused before any work; a missing DEM names the file
    let run = covrank(&["viewshed", "--dem", dem, "--x", "275", "--y", "295", "--out", "/tmp/x.jpg"]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("unsupported output format"));
    let run = covrank(&["viewshed", "--dem", "/nonexistent/dem.tif", "--x", "1", "--y", "1", "--out", out]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("/nonexistent/dem.tif"));
}
