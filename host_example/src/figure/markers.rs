//! Markers drawn on maps and in legends: rings, wedges, squares, discs, the observer, paths.

use plotters::prelude::*;

use super::{Area, DrawResult, rgb};
use crate::raster::{Rgb, colors};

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
