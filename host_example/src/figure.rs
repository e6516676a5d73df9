//! Figures: plotters charts drawn on an [`RgbImage`] with the bundled DejaVu Sans font (rendered
//! with ab_glyph, so no system font is needed), and the parts every map shares: axes in metres
//! with ticks at round numbers, a scale bar, a north arrow, colour bars with their units, and
//! legends of markers and colours.
//!
//! Maps are drawn north up: map x (east) grows to the right, map y (north) upwards, grid row 0 at
//! the top. Each cell is a square block of whole pixels ([`pixels_per_cell`]), so the plotting
//! area of a map is exactly `cols x rows` blocks.

use std::error::Error;
use std::path::Path;
use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;

use crate::contract::{GridGeometry, Point2};
use crate::raster::{RasterError, Rgb, RgbImage, colors};

/// A drawing area in pixel coordinates of the whole figure.
pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
/// What drawing returns: plotters' errors, boxed.
pub type DrawResult<T = ()> = Result<T, Box<dyn Error + Send + Sync>>;
/// The coordinates of a map: metres east and north, ticks at round numbers.
pub type MapCoord = Cartesian2d<Ticked, Ticked>;
/// A map chart on a figure.
pub type MapChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, MapCoord>;

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/LICENSE-DejaVu.txt`).
static DEJAVU_SANS: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
/// Larger figures are refused (about 200 MB of pixels).
const MAX_PIXELS: u64 = 64 << 20;

/// The bundled font, parsed once per process.
fn font() -> Result<&'static FontRef<'static>, RasterError> {
    static FONT: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(DEJAVU_SANS).ok()).as_ref().ok_or(RasterError::Font)
}

/// How a piece of text is drawn: its size in pixels (the em), its colour, where its anchor
/// point is (fractions of its width and line height from the top left: 0.5, 0.5 centres it) and
/// whether it runs upwards (rotated a quarter turn anticlockwise, as a y-axis title).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Label {
    /// em size, pixels
    pub size: f32,
    /// colour
    pub color: Rgb,
    /// anchor across the text: 0 left, 1 right
    pub h: f32,
    /// anchor down the line: 0 top, 1 bottom
    pub v: f32,
    /// runs upwards
    pub upwards: bool,
}

impl Label {
    /// Black text of `size` pixels anchored at its top left.
    pub fn new(size: f32) -> Self {
        Self { size, color: colors::BLACK, h: 0.0, v: 0.0, upwards: false }
    }
    /// The same text anchored at fractions (h, v) of its box.
    pub fn at(self, h: f32, v: f32) -> Self {
        Self { h, v, ..self }
    }
    /// The same text centred on its anchor.
    pub fn centred(self) -> Self {
        self.at(0.5, 0.5)
    }
    /// The same text running upwards.
    pub fn upwards(self) -> Self {
        Self { upwards: true, ..self }
    }
}

/// The width and line height of `s` at `size` pixels.
pub fn text_size(s: &str, size: f32) -> Result<(u32, u32), RasterError> {
    let f = font()?.as_scaled(PxScale::from(size));
    let (mut caret, mut prev) = (0.0f32, None);
    for ch in s.chars() {
        let id = f.glyph_id(ch);
        if let Some(p) = prev {
            caret += f.kern(p, id);
        }
        caret += f.h_advance(id);
        prev = Some(id);
    }
    Ok((caret.ceil() as u32, (f.ascent() - f.descent()).ceil() as u32))
}

/// Draws `s` on `a` with its anchor at (x, y), pixels of `a`: glyphs at their kerned advances
/// and side bearings, anti-aliased over what is below.
pub fn write(a: &Area<'_>, s: &str, l: Label, (x, y): (i32, i32)) -> DrawResult {
    let font = font()?;
    let scale = PxScale::from(l.size);
    let f = font.as_scaled(scale);
    let (ascent, height) = (f.ascent(), f.ascent() - f.descent());
    let mut coverage: Vec<(i32, i32, f32)> = Vec::new();
    let (mut caret, mut prev) = (0.0f32, None);
    for ch in s.chars() {
        let id = f.glyph_id(ch);
        if let Some(p) = prev {
            caret += f.kern(p, id);
        }
        let glyph = id.with_scale_and_position(scale, point(caret, ascent));
        caret += f.h_advance(id);
        prev = Some(id);
        if let Some(outline) = font.outline_glyph(glyph) {
            let b = outline.px_bounds();
            let (gx, gy) = (b.min.x as i32, b.min.y as i32);
            outline.draw(|px, py, c| coverage.push((gx + px as i32, gy + py as i32, c)));
        }
    }
    let (ox, oy) = ((caret * l.h).round() as i32, (height * l.v).round() as i32);
    let color = rgb(l.color);
    for (tx, ty, c) in coverage {
        if c > 0.01 {
            let (tx, ty) = (tx - ox, ty - oy);
            let p = if l.upwards { (x + ty, y - tx) } else { (x + tx, y + ty) };
            a.draw_pixel(p, &color.mix(f64::from(c.min(1.0))))?;
        }
    }
    Ok(())
}

/// A plotters colour.
pub fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// Draws a `width` x `height` figure on white with `draw` and returns its pixels; `path` names
/// the picture in errors.
pub fn render(
    width: u32,
    height: u32,
    path: &Path,
    draw: impl FnOnce(&Area<'_>) -> DrawResult,
) -> Result<RgbImage, RasterError> {
    font()?;
    if width == 0 || height == 0 || u64::from(width) * u64::from(height) > MAX_PIXELS {
        return Err(RasterError::TooLarge {
            path: path.display().to_string(),
            width: width.into(),
            height: height.into(),
        });
    }
    let mut img = RgbImage::new(width, height, colors::WHITE);
    {
        let root = BitMapBackend::with_buffer(img.bytes_mut(), (width, height)).into_drawing_area();
        draw(&root)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| RasterError::Draw { path: path.display().to_string(), reason: e.to_string() })?;
    }
    Ok(img)
}

/// [`render`], then writes the PNG.
pub fn save(
    path: &Path,
    width: u32,
    height: u32,
    draw: impl FnOnce(&Area<'_>) -> DrawResult,
) -> Result<(), RasterError> {
    render(width, height, path, draw)?.write_png(path)
}

// ---------------------------------------------------------------------------------------------
// ticks and scale

/// How many multiples of `step` lie in [lo, hi] (a relative 1e-9 of slack at the ends).
fn multiples(lo: f64, hi: f64, step: f64) -> (i64, i64) {
    let eps = 1e-9;
    ((lo / step - eps).ceil() as i64, (hi / step + eps).floor() as i64)
}

/// The round step, 1, 2 or 5 times a power of ten, that puts the most ticks in [lo, hi] without
/// exceeding `max_ticks` (at least 2). A degenerate range gives 1.
pub fn tick_step(lo: f64, hi: f64, max_ticks: usize) -> f64 {
    let (lo, hi) = (lo.min(hi), lo.max(hi));
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return 1.0;
    }
    let max = max_ticks.max(2) as i64;
    let mut mag = 10f64.powf((span / max as f64).log10().floor() - 1.0);
    loop {
        for m in [1.0, 2.0, 5.0] {
            let step = m * mag;
            let (a, b) = multiples(lo, hi, step);
            if b - a < max {
                return step;
            }
        }
        mag *= 10.0;
    }
}

/// Tick values at the multiples of [`tick_step`] within [lo, hi], ascending.
pub fn ticks(lo: f64, hi: f64, max_ticks: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let (lo, hi) = (lo.min(hi), lo.max(hi));
    let step = tick_step(lo, hi, max_ticks);
    let (a, b) = multiples(lo, hi, step);
    (a..=b).map(|k| if k == 0 { 0.0 } else { k as f64 * step }).collect()
}

/// An axis over [lo, hi] whose labelled ticks are [`ticks`] (no minor ticks).
#[derive(Debug, Clone, PartialEq)]
pub struct Ticked {
    lo: f64,
    hi: f64,
    step: f64,
    ticks: Vec<f64>,
    /// labels show values divided by this (1000: metres labelled in km)
    unit: f64,
}

impl Ticked {
    /// An axis over [lo, hi] with at most `max_ticks` ticks at round numbers; a degenerate range
    /// is widened to [lo, lo + 1].
    pub fn new(lo: f64, hi: f64, max_ticks: usize) -> Self {
        let hi = if hi - lo > 1e-12 * lo.abs().max(1.0) { hi } else { lo + 1.0 };
        Self { lo, hi, step: tick_step(lo, hi, max_ticks), ticks: ticks(lo, hi, max_ticks), unit: 1.0 }
    }
    /// An axis with the ticks given.
    pub fn with_ticks(lo: f64, hi: f64, ticks: Vec<f64>) -> Self {
        let step = if ticks.len() >= 2 { ticks[1] - ticks[0] } else { 1.0 };
        Self { lo, hi, step, ticks, unit: 1.0 }
    }
    /// The distance between ticks.
    pub fn spacing(&self) -> f64 {
        self.step
    }
    /// The tick values.
    pub fn ticks(&self) -> &[f64] {
        &self.ticks
    }
    /// The same axis labelled in units of `unit` (1000 for km on a metre axis).
    pub fn labelled_in(self, unit: f64) -> Self {
        Self { unit, ..self }
    }
    /// The label of the tick at `v`.
    pub fn label(&self, v: f64) -> String {
        tick_label(v / self.unit, self.step / self.unit)
    }
}

impl Ranged for Ticked {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;
    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let t = (value - self.lo) / (self.hi - self.lo);
        limit.0 + (t * f64::from(limit.1 - limit.0)).round() as i32
    }
    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        // the labelled (bold) points only
        if hint.weight().allow_light_points() { Vec::new() } else { self.ticks.clone() }
    }
    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

/// A tick label: as many decimals as `step` needs, a true minus sign.
pub fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 || step <= 0.0 { 0 } else { (-step.log10().floor()).max(0.0) as usize };
    let s = format!("{v:.decimals$}");
    let s = if s.trim_start_matches(['-', '0', '.']).is_empty() { s.trim_start_matches('-').to_string() } else { s };
    s.replacen('-', "\u{2212}", 1)
}

/// The length of a scale bar for a map `width_m` wide: the largest 1, 2 or 5 times a power of
/// ten at most a quarter of the width.
pub fn scale_bar_length(width_m: f64) -> f64 {
    if !(width_m.is_finite() && width_m > 0.0) {
        return 1.0;
    }
    let target = width_m / 4.0;
    let mag = 10f64.powf(target.log10().floor());
    [5.0, 2.0, 1.0].into_iter().map(|m| m * mag).find(|&l| l <= target * (1.0 + 1e-9)).unwrap_or(mag)
}

/// The label of a scale bar `len` metres long: metres, or kilometres from 1 km.
pub fn scale_label(len: f64) -> String {
    if len >= 1000.0 {
        format!("{} km", tick_label(len / 1000.0, len / 1000.0))
    } else {
        format!("{} m", tick_label(len, len))
    }
}

/// Mission-time ticks: the smallest of 5, 10, 15, 30, 60, 120 ... minutes that puts at most
/// `max_ticks` ticks in [0, t_max_s]; seconds.
pub fn time_ticks(t_max_s: f64, max_ticks: usize) -> Vec<f64> {
    if !(t_max_s.is_finite() && t_max_s > 0.0) {
        return vec![0.0];
    }
    let mut step = [300.0, 600.0, 900.0, 1800.0, 3600.0]
        .into_iter()
        .find(|&s| ((t_max_s / s).floor() as usize) < max_ticks.max(2))
        .unwrap_or(7200.0);
    while (t_max_s / step).floor() as usize >= max_ticks.max(2) {
        step *= 2.0;
    }
    (0..=(t_max_s / step + 1e-9).floor() as usize).map(|k| k as f64 * step).collect()
}

/// A mission time as h:mm.
pub fn clock_label(t_s: f64) -> String {
    let m = (t_s / 60.0).round().max(0.0) as u64;
    format!("{}:{:02}", m / 60, m % 60)
}

// ---------------------------------------------------------------------------------------------
// maps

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
fn plot_rect<DB: DrawingBackend, CT: CoordTranslate>(chart: &ChartContext<'_, DB, CT>) -> (i32, i32, i32, i32) {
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

// ---------------------------------------------------------------------------------------------
// markers and legends

/// What a legend entry shows; the same drawing marks the map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Key {
    /// a filled square of a colour
    Swatch(Rgb),
    /// a ring (a panorama)
    Ring(Rgb),
    /// a wedge pointing north-east (a pointed observation)
    Wedge(Rgb),
    /// a small square (the start)
    Square(Rgb),
    /// a disc (the rover)
    Disc(Rgb),
    /// a solid line (a path driven)
    Line(Rgb),
    /// a dashed line (a planned route)
    Dashed(Rgb),
    /// a dashed circle (a range limit)
    Circle(Rgb),
    /// a ringed cross (an observer)
    Observer(Rgb),
}

/// A legend entry.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// what it shows
    pub key: Key,
    /// what it means
    pub label: String,
}

impl Entry {
    /// An entry.
    pub fn new(key: Key, label: impl Into<String>) -> Self {
        Self { key, label: label.into() }
    }
}

/// A ring of radius `r` pixels, outlined in black.
pub fn ring(a: &Area<'_>, (x, y): (i32, i32), r: i32, c: Rgb) -> DrawResult {
    for d in [-2, 2] {
        a.draw(&Circle::new((x, y), r + d, BLACK))?;
    }
    for d in [-1, 0, 1] {
        a.draw(&Circle::new((x, y), r + d, rgb(c)))?;
    }
    Ok(())
}

/// A wedge `len` pixels long centred on bearing `az_deg` (clockwise from north), `fov_deg` wide.
pub fn wedge(a: &Area<'_>, (x, y): (i32, i32), len: f64, az_deg: f64, fov_deg: f64, c: Rgb) -> DrawResult {
    let fov = fov_deg.clamp(10.0, 359.0);
    let n = 12;
    let mut pts = vec![(x, y)];
    for k in 0..=n {
        let b = (az_deg - fov / 2.0 + fov * k as f64 / n as f64).to_radians();
        pts.push((x + (len * b.sin()).round() as i32, y - (len * b.cos()).round() as i32));
    }
    a.draw(&Polygon::new(pts.clone(), rgb(c).filled()))?;
    pts.push((x, y));
    a.draw(&PathElement::new(pts, BLACK.stroke_width(1)))?;
    a.draw(&Circle::new((x, y), 3, BLACK.filled()))?;
    Ok(())
}

/// A filled square `half` pixels from the centre to each side, outlined in black.
pub fn square(a: &Area<'_>, (x, y): (i32, i32), half: i32, c: Rgb) -> DrawResult {
    a.draw(&Rectangle::new([(x - half - 1, y - half - 1), (x + half + 1, y + half + 1)], BLACK.filled()))?;
    a.draw(&Rectangle::new([(x - half + 1, y - half + 1), (x + half - 1, y + half - 1)], rgb(c).filled()))?;
    Ok(())
}

/// A filled disc, outlined in black.
pub fn disc(a: &Area<'_>, (x, y): (i32, i32), r: i32, c: Rgb) -> DrawResult {
    a.draw(&Circle::new((x, y), r + 2, BLACK.filled()))?;
    a.draw(&Circle::new((x, y), r, rgb(c).filled()))?;
    Ok(())
}

/// An observer: a white-ringed cross of colour `c`, outlined in black.
pub fn observer(a: &Area<'_>, (x, y): (i32, i32), c: Rgb) -> DrawResult {
    a.draw(&Circle::new((x, y), 7, WHITE.filled()))?;
    a.draw(&Circle::new((x, y), 7, BLACK))?;
    a.draw(&Circle::new((x, y), 4, rgb(c).filled()))?;
    for (dx, dy) in [(1, 0), (0, 1)] {
        let (p, q) = ((x - 12 * dx, y - 12 * dy), (x + 12 * dx, y + 12 * dy));
        a.draw(&PathElement::new(vec![p, q], BLACK.stroke_width(3)))?;
        a.draw(&PathElement::new(vec![p, q], rgb(c).stroke_width(1)))?;
    }
    Ok(())
}

/// A polyline in colour `c`, `width` pixels wide over a black casing.
pub fn path(a: &Area<'_>, pts: &[(i32, i32)], c: Rgb, width: u32) -> DrawResult {
    if pts.len() >= 2 {
        a.draw(&PathElement::new(pts.to_vec(), BLACK.stroke_width(width + 2)))?;
        a.draw(&PathElement::new(pts.to_vec(), rgb(c).stroke_width(width)))?;
    }
    Ok(())
}

/// A dashed polyline: `dash` pixels drawn, `dash` skipped, along the whole line.
pub fn dashed(a: &Area<'_>, pts: &[(i32, i32)], c: Rgb, width: u32, dash: f64) -> DrawResult {
    let mut along = 0.0;
    for w in pts.windows(2) {
        let (p, q) = ((f64::from(w[0].0), f64::from(w[0].1)), (f64::from(w[1].0), f64::from(w[1].1)));
        let len = (q.0 - p.0).hypot(q.1 - p.1);
        let mut s = 0.0;
        while s < len {
            let phase = (along + s) % (2.0 * dash);
            let run = if phase < dash { (dash - phase).min(len - s) } else { (2.0 * dash - phase).min(len - s) };
            if phase < dash {
                let at = |u: f64| {
                    ((p.0 + (q.0 - p.0) * u / len).round() as i32, (p.1 + (q.1 - p.1) * u / len).round() as i32)
                };
                a.draw(&PathElement::new(vec![at(s), at(s + run)], rgb(c).stroke_width(width)))?;
            }
            s += run.max(1e-6);
        }
        along += len;
    }
    Ok(())
}

/// A dashed circle of radius `r` pixels.
pub fn dashed_circle(a: &Area<'_>, (x, y): (i32, i32), r: f64, c: Rgb) -> DrawResult {
    let n = ((r * std::f64::consts::TAU / 4.0).ceil() as usize).clamp(16, 4096);
    let pts: Vec<(i32, i32)> = (0..=n)
        .map(|k| {
            let b = std::f64::consts::TAU * k as f64 / n as f64;
            (x + (r * b.cos()).round() as i32, y + (r * b.sin()).round() as i32)
        })
        .collect();
    dashed(a, &pts, colors::BLACK, 3, 6.0)?;
    dashed(a, &pts, c, 1, 6.0)
}

/// Draws `key` centred on (x, y) as a legend shows it.
pub fn draw_key(a: &Area<'_>, key: Key, (x, y): (i32, i32)) -> DrawResult {
    match key {
        Key::Swatch(c) => {
            a.draw(&Rectangle::new([(x - 9, y - 7), (x + 9, y + 7)], rgb(c).filled()))?;
            a.draw(&Rectangle::new([(x - 9, y - 7), (x + 9, y + 7)], BLACK.stroke_width(1)))?;
        }
        Key::Ring(c) => ring(a, (x, y), 5, c)?,
        Key::Wedge(c) => wedge(a, (x - 6, y + 6), 16.0, 45.0, 40.0, c)?,
        Key::Square(c) => square(a, (x, y), 5, c)?,
        Key::Disc(c) => disc(a, (x, y), 4, c)?,
        Key::Line(c) => path(a, &[(x - 10, y), (x + 10, y)], c, 2)?,
        Key::Dashed(c) => dashed(a, &[(x - 11, y), (x + 11, y)], c, 2, 5.0)?,
        Key::Circle(c) => {
            a.draw(&Circle::new((x, y), 8, BLACK.stroke_width(1)))?;
            a.draw(&Circle::new((x, y), 7, rgb(c)))?;
        }
        Key::Observer(c) => observer(a, (x, y), c)?,
    }
    Ok(())
}

/// Legend layout: the width of a key and the gaps around it, pixels.
const KEY_W: u32 = 26;
const KEY_GAP: u32 = 6;
const ENTRY_GAP: u32 = 20;
/// The height of a legend row, pixels.
pub const LEGEND_ROW: u32 = 22;
/// The text size of legends and colour bars.
pub const LEGEND_TEXT: f32 = 14.0;

/// Where legend entries go when they flow left to right in rows at most `avail` pixels wide:
/// for each entry of width `widths[i]` (key and label), its x offset and its row. An entry wider
/// than a row gets a row of its own.
pub fn flow(widths: &[u32], avail: u32) -> Vec<(u32, u32)> {
    let mut out = Vec::with_capacity(widths.len());
    let (mut x, mut row) = (0u32, 0u32);
    for &w in widths {
        if x > 0 && x + w > avail {
            x = 0;
            row += 1;
        }
        out.push((x, row));
        x += w + ENTRY_GAP;
    }
    out
}

/// The height [`legend`] takes for `entries` after an optional `title` in rows `avail` wide.
pub fn legend_height(avail: u32, title: Option<&str>, entries: &[Entry]) -> Result<u32, RasterError> {
    let width = |s: &str| text_size(s, LEGEND_TEXT).map(|b| b.0);
    let mut widths = Vec::with_capacity(entries.len() + 1);
    if let Some(t) = title {
        widths.push(width(t)?);
    }
    for e in entries {
        widths.push(KEY_W + KEY_GAP + width(&e.label)?);
    }
    Ok(flow(&widths, avail).last().map_or(0, |&(_, row)| (row + 1) * LEGEND_ROW))
}

/// Draws a legend with its top-left corner at (x, y), flowing in rows `avail` pixels wide, after
/// an optional `title` on the first row; returns the height used.
pub fn legend(a: &Area<'_>, (x, y): (i32, i32), avail: u32, title: Option<&str>, entries: &[Entry]) -> DrawResult<u32> {
    let mut widths = Vec::with_capacity(entries.len() + 1);
    if let Some(t) = title {
        widths.push(text_size(t, LEGEND_TEXT)?.0);
    }
    for e in entries {
        widths.push(KEY_W + KEY_GAP + text_size(&e.label, LEGEND_TEXT)?.0);
    }
    let places = flow(&widths, avail);
    let mut rows = 0;
    let label_style = Label::new(LEGEND_TEXT).at(0.0, 0.5);
    for (k, &(dx, row)) in places.iter().enumerate() {
        let (ex, ey) = (x + dx as i32, y + (row * LEGEND_ROW + LEGEND_ROW / 2) as i32);
        rows = rows.max(row + 1);
        match (title, k) {
            (Some(t), 0) => write(a, t, label_style, (ex, ey))?,
            _ => {
                let e = &entries[k - usize::from(title.is_some())];
                draw_key(a, e.key, (ex + (KEY_W / 2) as i32, ey))?;
                write(a, &e.label, label_style, (ex + (KEY_W + KEY_GAP) as i32, ey))?;
            }
        }
    }
    Ok(rows * LEGEND_ROW)
}

/// The height [`colour_bar`] takes, pixels.
pub const COLOUR_BAR_H: u32 = 62;

/// A horizontal colour bar of `ramp` over [lo, hi] with ticks at round values and `label` (the
/// quantity and its unit) below, in a `width`-pixel-wide box whose top-left corner is (x, y).
pub fn colour_bar(
    a: &Area<'_>,
    (x, y): (i32, i32),
    width: u32,
    (lo, hi): (f64, f64),
    ramp: &dyn Fn(f64) -> Rgb,
    label: &str,
) -> DrawResult {
    let hi = if hi - lo > 1e-9 * lo.abs().max(1.0) { hi } else { lo + 1.0 };
    let area = a.clone().shrink((x, y), (width, COLOUR_BAR_H));
    let axis = Ticked::new(lo, hi, (width / 60).max(2) as usize);
    let mut chart = ChartBuilder::on(&area)
        .margin_left(12)
        .margin_right(12)
        .x_label_area_size(COLOUR_BAR_H - 16)
        .build_cartesian_2d(axis.clone(), Ticked::with_ticks(0.0, 1.0, Vec::new()))?;
    axes(&area, &mut chart, None)?;
    label_axes(&area, &chart, Some((&axis, label)), None)?;
    let (w, h) = chart.plotting_area().dim_in_pixel();
    let mut img = RgbImage::new(w, h, colors::WHITE);
    for px in 0..w {
        let c = ramp(f64::from(px) / f64::from(w.saturating_sub(1).max(1)));
        for py in 0..h {
            img.set(px, py, c);
        }
    }
    let Some(element) = BitMapElement::with_owned_buffer((lo, 1.0), (w, h), img.into_bytes()) else {
        return Err("a colour bar of the wrong size".into());
    };
    chart.draw_series(std::iter::once(element))?;
    let (l, t, r, b) = plot_rect(&chart);
    a.draw(&Rectangle::new([(l - 1, t - 1), (r, b)], BLACK.stroke_width(1)))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
