//! Figures: plotters charts drawn on an [`RgbImage`] with the bundled DejaVu Sans font (rendered
//! with ab_glyph, so no system font is needed), and the parts every map shares: axes in metres
//! with ticks at round numbers, a scale bar, a north arrow, colour bars with their units, and
//! legends of markers and colours.
//!
//! Maps are drawn north up: map x (east) grows to the right, map y (north) upwards, grid row 0 at
//! the top. Each cell is a square block of whole pixels ([`pixels_per_cell`]), so the plotting
//! area of a map is exactly `cols x rows` blocks.

mod legend;
mod map;
mod markers;
#[cfg(test)]
mod tests;
mod text;
mod ticks;

pub use self::legend::{
    COLOUR_BAR_H, Entry, Key, LEGEND_ROW, LEGEND_TEXT, colour_bar, draw_key, flow, legend, legend_height,
};
pub use self::map::{
    MAP_BOTTOM, MAP_LEFT, MAP_RIGHT, MAP_TOP, PixelRect, axes, corner_boxes, draw_raster, extent, free_place,
    label_axes, map_chart, map_furniture, map_panel_size, map_plot_size, pixels_per_cell, px,
};
pub use self::markers::{dashed, dashed_circle, disc, observer, path, ring, square, wedge};
use self::text::font;
pub use self::text::{Label, text_size, write};
pub use self::ticks::{Ticked, clock_label, scale_bar_length, scale_label, tick_label, tick_step, ticks, time_ticks};

use std::error::Error;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::raster::{RasterError, Rgb, RgbImage, colors};

/// A drawing area in pixel coordinates of the whole figure.
pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
/// What drawing returns: plotters' errors, boxed.
pub type DrawResult<T = ()> = Result<T, Box<dyn Error + Send + Sync>>;
/// The coordinates of a map: metres east and north, ticks at round numbers.
pub type MapCoord = Cartesian2d<Ticked, Ticked>;
/// A map chart on a figure.
pub type MapChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, MapCoord>;

/// Larger figures are refused (about 200 MB of pixels).
const MAX_PIXELS: u64 = 64 << 20;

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
