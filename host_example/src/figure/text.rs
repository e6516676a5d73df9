//! Text: the bundled font, how a label is placed, its measured size, and drawing it.

use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use plotters::prelude::*;

use super::{Area, DrawResult, rgb};
use crate::raster::{RasterError, Rgb, colors};

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/LICENSE-DejaVu.txt`).
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The bundled font, parsed once per process.
pub(super) fn font() -> Result<&'static FontRef<'static>, RasterError> {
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
