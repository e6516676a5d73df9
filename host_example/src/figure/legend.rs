//! Legends and colour bars: what an entry shows, entries flowed into rows, the colour bar with
//! its ticks and units.

use plotters::prelude::*;

use super::map::plot_rect;
use super::{
    Area, DrawResult, Label, Ticked, axes, dashed, disc, label_axes, observer, path, rgb, ring, square, text_size,
    wedge, write,
};
use crate::raster::{RasterError, Rgb, RgbImage, colors};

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
