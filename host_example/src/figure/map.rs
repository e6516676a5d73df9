//! Maps: the panel layout around a north-up map, its chart with axes in metres, the raster, the
//! map-to-pixel transform and the furniture (scale bar, north arrow) placed in free corners.

use plotters::prelude::*;

use super::{Area, DrawResult, Label, MapChart, Ticked, rgb, scale_bar_length, scale_label, text_size, write};
use crate::contract::{GridGeometry, Point2};
use crate::raster::{Rgb, RgbImage};

/// Room around a map's plotting area: the panel title above, the y axis and its labels to the
/// left, the x axis below.
pub const MAP_TOP: u32 = 30;
/// See [`MAP_TOP`].
pub const MAP_LEFT: u32 = 72;
/// See [`MAP_TOP`].
pub const MAP_BOTTOM: u32 = 46;
/// See [`MAP_TOP`].
pub const MAP_RIGHT: u32 = 16;

/// Whole pixels per cell so that the longer side of the map is at most about `target` pixels
/// (1 to 16).
pub fn pixels_per_cell(g: &GridGeometry, target: u32) -> u32 {
    let n = g.rows.max(g.cols).max(1) as u64;
    (u64::from(target) / n).clamp(1, 16) as u32
}

/// The plotting area of a map, pixels.
pub fn map_plot_size(g: &GridGeometry, ppc: u32) -> (u32, u32) {
    (g.cols as u32 * ppc, g.rows as u32 * ppc)
}

/// The size of a map panel (plotting area and the room around it), pixels.
pub fn map_panel_size(g: &GridGeometry, ppc: u32) -> (u32, u32) {
    let (w, h) = map_plot_size(g, ppc);
    (MAP_LEFT + w + MAP_RIGHT, MAP_TOP + h + MAP_BOTTOM)
}

/// West, east, south and north edges of the grid, metres.
pub fn extent(g: &GridGeometry) -> (f64, f64, f64, f64) {
    let x1 = g.origin_x + g.cols as f64 * g.cell_size;
    let y0 = g.origin_y - g.rows as f64 * g.cell_size;
    (g.origin_x, x1, y0, g.origin_y)
}

/// Draws a map panel's title and axes on `area` (sized by [`map_panel_size`]) and returns the
/// chart, in metres. Draw the raster with [`draw_raster`] before the markers.
pub fn map_chart<'a, 'b>(area: &'a Area<'b>, g: &GridGeometry, title: &str) -> DrawResult<MapChart<'a, 'b>> {
    write(area, title, Label::new(17.0), (MAP_LEFT as i32, 4))?;
    let (x0, x1, y0, y1) = extent(g);
    let (w, h) = area.dim_in_pixel();
    let (pw, ph) = (w.saturating_sub(MAP_LEFT + MAP_RIGHT), h.saturating_sub(MAP_TOP + MAP_BOTTOM));
    // room for a label every 70 px across, 40 px up
    let (nx, ny) = ((pw / 70).max(2) as usize, (ph / 40).max(2) as usize);
    let (xa, ya) = (Ticked::new(x0, x1, nx), Ticked::new(y0, y1, ny));
    // kilometres once the ticks are a kilometre apart or more
    let (unit, name) = if xa.spacing().max(ya.spacing()) >= 1000.0 { (1000.0, "km") } else { (1.0, "m") };
    let (xa, ya) = (xa.labelled_in(unit), ya.labelled_in(unit));
    let (x_title, y_title) = (format!("x (east), {name}"), format!("y (north), {name}"));
    let mut chart = ChartBuilder::on(area)
        .margin_top(MAP_TOP)
        .margin_right(MAP_RIGHT)
        .x_label_area_size(MAP_BOTTOM)
        .y_label_area_size(MAP_LEFT)
        .build_cartesian_2d(xa.clone(), ya.clone())?;
    axes(area, &mut chart, None)?;
    label_axes(area, &chart, Some((&xa, &x_title)), Some((&ya, &y_title)))?;
    Ok(chart)
}

/// The tick marks and axis lines of a chart, and its grid lines in `grid` when given.
pub fn axes(_area: &Area<'_>, chart: &mut MapChart<'_, '_>, grid: Option<Rgb>) -> DrawResult {
    let invisible = ("sans-serif", 13).into_font().color(&TRANSPARENT);
    let mut mesh = chart.configure_mesh();
    mesh.label_style(invisible).light_line_style(TRANSPARENT).set_all_tick_mark_size(5);
    match grid {
        Some(c) => mesh.bold_line_style(rgb(c)),
        None => mesh.disable_mesh(),
    };
    mesh.draw()?;
    Ok(())
}

/// The tick labels and titles of a chart's axes, on `area` (the area the chart was built on).
pub fn label_axes(
    area: &Area<'_>,
    chart: &MapChart<'_, '_>,
    x: Option<(&Ticked, &str)>,
    y: Option<(&Ticked, &str)>,
) -> DrawResult {
    let (bx, by) = area.get_base_pixel();
    let (l, t, r, b) = plot_rect(chart);
    let (xr, yr) = (chart.x_range(), chart.y_range());
    if let Some((axis, title)) = x {
        for &v in axis.ticks() {
            let (px, _) = chart.backend_coord(&(v, yr.start));
            write(area, &axis.label(v), Label::new(13.0).at(0.5, 0.0), (px - bx, b - by + 7))?;
        }
        if !title.is_empty() {
            write(area, title, Label::new(14.0).at(0.5, 0.0), ((l + r) / 2 - bx, b - by + 24))?;
        }
    }
    if let Some((axis, title)) = y {
        let mut widest = 0;
        for &v in axis.ticks() {
            let (_, py) = chart.backend_coord(&(xr.start, v));
            let s = axis.label(v);
            widest = widest.max(text_size(&s, 13.0)?.0 as i32);
            write(area, &s, Label::new(13.0).at(1.0, 0.5), (l - bx - 8, py - by))?;
        }
        if !title.is_empty() {
            let h = text_size(title, 14.0)?.1 as i32;
            write(area, title, Label::new(14.0).at(0.5, 0.0).upwards(), (l - bx - 14 - widest - h, (t + b) / 2 - by))?;
        }
    }
    Ok(())
}

/// Fills the plotting area of `chart` with the picture `image(width, height)` makes.
pub fn draw_raster(chart: &mut MapChart<'_, '_>, image: impl FnOnce(u32, u32) -> RgbImage) -> DrawResult {
    let (w, h) = chart.plotting_area().dim_in_pixel();
    let img = image(w, h);
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let Some(element) = BitMapElement::with_owned_buffer((xr.start, yr.end), (w, h), img.into_bytes()) else {
        return Err("a raster of the wrong size".into());
    };
    chart.draw_series(std::iter::once(element))?;
    Ok(())
}

/// The pixel of a map point.
pub fn px(chart: &MapChart<'_, '_>, p: &Point2) -> (i32, i32) {
    chart.backend_coord(&(p.x, p.y))
}

/// The plotting area of a chart: left, top, right, bottom pixels.
pub(super) fn plot_rect<DB: DrawingBackend, CT: CoordTranslate>(
    chart: &ChartContext<'_, DB, CT>,
) -> (i32, i32, i32, i32) {
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    (xr.start, yr.start, xr.end, yr.end)
}

/// A rectangle of pixels: left, top, right, bottom.
pub type PixelRect = (i32, i32, i32, i32);

/// Boxes of `size` pixels `inset` pixels inside the corners of `plot`: lower left, lower right,
/// upper left, upper right.
pub fn corner_boxes(plot: PixelRect, (w, h): (i32, i32), inset: i32) -> [PixelRect; 4] {
    let (l, t, r, b) = plot;
    let at = |x: i32, y: i32| (x, y, x + w, y + h);
    [
        at(l + inset, b - inset - h),
        at(r - inset - w, b - inset - h),
        at(l + inset, t + inset),
        at(r - inset - w, t + inset),
    ]
}

/// Of the `candidates` (in order of preference), the one that covers the fewest of the points
/// `avoid` (grown by `clearance` pixels) without overlapping a box `taken`.
pub fn free_place(candidates: &[PixelRect], avoid: &[(i32, i32)], clearance: i32, taken: &[PixelRect]) -> PixelRect {
    let overlaps = |a: &PixelRect, b: &PixelRect| a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3;
    let covered = |c: &PixelRect| {
        avoid
            .iter()
            .filter(|&&(x, y)| {
                x >= c.0 - clearance && x <= c.2 + clearance && y >= c.1 - clearance && y <= c.3 + clearance
            })
            .count()
    };
    candidates
        .iter()
        .filter(|c| !taken.iter().any(|t| overlaps(c, t)))
        .min_by_key(|c| covered(c))
        .or(candidates.first())
        .copied()
        .unwrap_or_default()
}

/// A scale bar and a north arrow inside a map's plotting area, in the corners that cover the
/// fewest of the pixels `avoid` (the markers): the scale bar preferably lower left, the north
/// arrow upper right.
pub fn map_furniture(root: &Area<'_>, chart: &MapChart<'_, '_>, g: &GridGeometry, avoid: &[(i32, i32)]) -> DrawResult {
    let plot = plot_rect(chart);
    let (l, _, r, _) = plot;
    let (x0, x1, _, _) = extent(g);
    let width_m = x1 - x0;
    let len = scale_bar_length(width_m);
    let len_px = (len / width_m * f64::from(r - l)).round() as i32;
    let label = scale_label(len);
    let (tw, _) = text_size(&label, 13.0)?;
    let box_w = len_px.max(tw as i32) + 16;
    let bar = free_place(&corner_boxes(plot, (box_w, 36), 8), avoid, 6, &[]);
    let arrow_corners = corner_boxes(plot, (32, 52), 8);
    let arrow = free_place(&[arrow_corners[3], arrow_corners[2], arrow_corners[1], arrow_corners[0]], avoid, 6, &[bar]);
    let backing = ShapeStyle::from(&WHITE.mix(0.85)).filled();
    for (x0, y0, x1, y1) in [bar, arrow] {
        root.draw(&Rectangle::new([(x0, y0), (x1, y1)], backing))?;
        root.draw(&Rectangle::new([(x0, y0), (x1, y1)], BLACK.stroke_width(1)))?;
    }
    let (bx, by) = (bar.0, bar.1);
    let (sx, sy) = (bx + (box_w - len_px) / 2, by + 24);
    root.draw(&Rectangle::new([(sx, sy), (sx + len_px / 2, sy + 6)], BLACK.filled()))?;
    root.draw(&Rectangle::new([(sx, sy), (sx + len_px, sy + 6)], BLACK.stroke_width(1)))?;
    write(root, &label, Label::new(13.0).centred(), (bx + box_w / 2, by + 12))?;
    // north arrow: a split triangle under an N
    let (cx, top) = (arrow.0 + 16, arrow.1);
    write(root, "N", Label::new(15.0).centred(), (cx, top + 11))?;
    let (tip, base) = ((cx, top + 20), top + 46);
    root.draw(&Polygon::new(vec![tip, (cx - 9, base), (cx, base - 7)], BLACK.filled()))?;
    root.draw(&Polygon::new(vec![tip, (cx + 9, base), (cx, base - 7)], WHITE.filled()))?;
    root.draw(&PathElement::new(
        vec![tip, (cx - 9, base), (cx, base - 7), (cx + 9, base), tip],
        BLACK.stroke_width(1),
    ))?;
    Ok(())
}
