//! The figure helpers' tests.

use super::*;
use crate::contract::GridGeometry;

#[test]
fn ticks_fall_on_round_numbers() {
    assert_eq!(ticks(0.0, 64.0, 7), vec![0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0]);
    assert_eq!(ticks(0.0, 32.0, 7), vec![0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]);
    assert_eq!(ticks(0.0, 1.0, 5), vec![0.0, 0.5, 1.0]);
    assert_eq!(ticks(0.0, 1.0, 6), vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]);
    // the volcano DEM: x 0 .. 610 m, y 0 .. 870 m
    assert_eq!(ticks(0.0, 610.0, 8), vec![0.0, 100.0, 200.0, 300.0, 400.0, 500.0, 600.0]);
    assert_eq!(ticks(0.0, 870.0, 10), vec![0.0, 100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0]);
    // an elevation range that does not start at a round number
    assert_eq!(ticks(-3.7, 2.4, 6), vec![-3.0, -2.0, -1.0, 0.0, 1.0, 2.0]);
    assert_eq!(ticks(94.0, 195.0, 6), vec![100.0, 120.0, 140.0, 160.0, 180.0]);
    assert_eq!(tick_step(0.0, 0.0, 5), 1.0);
    assert!(ticks(0.0, f64::NAN, 5).is_empty());
    for (lo, hi, n) in [(0.0, 1.0, 6), (-5.2, 17.9, 4), (1234.0, 1250.0, 9), (0.0, 0.003, 5)] {
        let t = ticks(lo, hi, n);
        assert!(t.len() >= 2 && t.len() <= n, "{lo} .. {hi}: {t:?}");
        assert!(t.iter().all(|&v| v >= lo - 1e-9 && v <= hi + 1e-9), "{t:?}");
    }
}

#[test]
fn tick_labels_have_the_decimals_the_step_needs() {
    assert_eq!(tick_label(20.0, 10.0), "20");
    assert_eq!(tick_label(0.6000000000000001, 0.2), "0.6");
    assert_eq!(tick_label(-3.0, 1.0), "\u{2212}3");
    assert_eq!(tick_label(-0.0, 1.0), "0");
    assert_eq!(tick_label(-1e-12, 0.5), "0.0");
    assert_eq!(tick_label(0.025, 0.005), "0.025");
}

#[test]
fn scale_bars_and_time_ticks_are_round() {
    assert_eq!(scale_bar_length(64.0), 10.0);
    assert_eq!(scale_bar_length(32.0), 5.0);
    assert_eq!(scale_bar_length(610.0), 100.0);
    assert_eq!(scale_bar_length(870.0), 200.0);
    assert_eq!(scale_bar_length(8.0), 2.0);
    assert_eq!(scale_bar_length(29_700.0), 5000.0);
    assert_eq!(scale_label(5000.0), "5 km");
    assert_eq!(scale_label(200.0), "200 m");
    assert_eq!(scale_label(0.5), "0.5 m");
    // a kilometre-scale axis labelled in km
    let a = Ticked::new(-14_877.0, 14_822.0, 7).labelled_in(1000.0);
    assert_eq!(a.ticks(), &[-10_000.0, -5000.0, 0.0, 5000.0, 10_000.0]);
    assert_eq!(a.label(-5000.0), "\u{2212}5");
    assert_eq!(Ticked::new(0.0, 2.5, 6).label(1.5), "1.5");
    assert_eq!(time_ticks(4.0 * 3600.0, 10), (0..=8).map(|k| k as f64 * 1800.0).collect::<Vec<_>>());
    assert_eq!(time_ticks(1.5 * 3600.0, 10), (0..=9).map(|k| k as f64 * 600.0).collect::<Vec<_>>());
    assert_eq!(time_ticks(1.5 * 3600.0, 7), (0..=6).map(|k| k as f64 * 900.0).collect::<Vec<_>>());
    assert_eq!(time_ticks(30.0 * 3600.0, 10).get(1), Some(&(4.0 * 3600.0)));
    assert_eq!(clock_label(5400.0), "1:30");
    assert_eq!(clock_label(0.0), "0:00");
}

#[test]
fn the_scale_bar_and_north_arrow_take_free_corners() {
    let plot = (0, 0, 400, 300);
    let corners = corner_boxes(plot, (60, 30), 8);
    assert_eq!(corners[0], (8, 262, 68, 292));
    assert_eq!(corners[3], (332, 8, 392, 38));
    // nothing to avoid: the first choice
    assert_eq!(free_place(&corners, &[], 6, &[]), corners[0]);
    // a marker in the lower left (or just outside it, within the clearance) moves the box
    assert_eq!(free_place(&corners, &[(30, 280)], 6, &[]), corners[1]);
    assert_eq!(free_place(&corners, &[(72, 280)], 6, &[]), corners[1]);
    assert_eq!(free_place(&corners, &[(80, 280)], 6, &[]), corners[0]);
    // a box already placed is not overlapped; when every corner is busy, the least busy
    assert_eq!(free_place(&corners, &[], 6, &[corners[0]]), corners[1]);
    let busy = [(30, 280), (31, 280), (350, 280), (350, 281), (30, 20), (350, 20), (351, 20)];
    assert_eq!(free_place(&corners, &busy, 6, &[]), corners[2]);
}

#[test]
fn legend_entries_flow_into_rows() {
    // 100 + 20 + 100 fits in 230; the third wraps; a too-wide entry sits alone
    assert_eq!(flow(&[100, 100, 100], 230), vec![(0, 0), (120, 0), (0, 1)]);
    assert_eq!(flow(&[500, 50], 230), vec![(0, 0), (0, 1)]);
    assert_eq!(flow(&[], 100), vec![]);
}

#[test]
fn a_map_panel_has_its_axes_legend_and_raster_where_the_layout_says() {
    let g = GridGeometry::new(20, 30, 2.0, 100.0, 500.0).expect("geometry");
    let ppc = pixels_per_cell(&g, 300);
    assert_eq!(ppc, 10);
    let (w, h) = map_panel_size(&g, ppc);
    let legend_top = h as i32;
    let img = render(w, h + 40, Path::new("test.png"), |root| {
        let panel = root.clone().shrink((0, 0), (w, h));
        let mut chart = map_chart(&panel, &g, "A map")?;
        draw_raster(&mut chart, |pw, ph| RgbImage::new(pw, ph, colors::GREEN))?;
        map_furniture(root, &chart, &g, &[])?;
        legend(
            root,
            (MAP_LEFT as i32, legend_top),
            w - MAP_LEFT,
            None,
            &[Entry::new(Key::Swatch(colors::RED), "red")],
        )?;
        Ok(())
    })
    .expect("rendered");
    assert_eq!((img.width(), img.height()), (w, h + 40));
    // the plotting area is exactly cols x rows blocks of ppc pixels, filled by the raster
    let (pw, ph) = map_plot_size(&g, ppc);
    assert_eq!((pw, ph), (300, 200));
    let inside = |x: u32, y: u32| img.get(MAP_LEFT + x, MAP_TOP + y);
    assert_eq!(inside(pw / 2, ph / 2), Some(colors::GREEN));
    assert_eq!(inside(pw - 60, ph - 3), Some(colors::GREEN), "the scale bar stays in the lower left");
    // the axis labels are drawn in the left and bottom margins
    let dark = |x0: u32, y0: u32, x1: u32, y1: u32| {
        (y0..y1)
            .flat_map(|y| (x0..x1).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get(x, y).is_some_and(|c| c[0] < 100))
            .count()
    };
    assert!(dark(0, MAP_TOP, MAP_LEFT - 4, MAP_TOP + ph) > 50, "y tick labels");
    assert!(dark(MAP_LEFT, MAP_TOP + ph + 4, MAP_LEFT + pw, h) > 50, "x tick labels");
    assert!(dark(MAP_LEFT, 0, MAP_LEFT + 100, MAP_TOP - 4) > 20, "title");
    // the scale bar's black half and the north arrow lie inside the plotting area
    assert!(dark(MAP_LEFT, MAP_TOP + ph - 50, MAP_LEFT + 80, MAP_TOP + ph) > 30, "scale bar");
    assert!(dark(MAP_LEFT + pw - 45, MAP_TOP, MAP_LEFT + pw, MAP_TOP + 60) > 30, "north arrow");
    // the legend's red swatch
    let red = (legend_top as u32..h + 40)
        .flat_map(|y| (MAP_LEFT..MAP_LEFT + 40).map(move |x| (x, y)))
        .filter(|&(x, y)| img.get(x, y) == Some(colors::RED))
        .count();
    assert!(red > 100, "{red} red legend pixels");
}

#[test]
fn oversized_figures_are_refused() {
    let err = render(100_000, 100_000, Path::new("big.png"), |_| Ok(())).expect_err("too large");
    assert!(matches!(err, RasterError::TooLarge { .. }), "{err}");
    assert!(render(0, 10, Path::new("empty.png"), |_| Ok(())).is_err());
}
