//! A small raster drawing kit for the demo's pictures: an RGB canvas, lines, discs, rectangles,
//! a 5x7 bitmap font, colour ramps, hillshading and PNG output (the `png` crate).

use std::path::Path;

use crate::contract::Grid;

/// An RGB colour.
pub type Rgb = [u8; 3];

/// Named colours.
pub mod colors {
    use super::Rgb;
    /// white
    pub const WHITE: Rgb = [255, 255, 255];
    /// black
    pub const BLACK: Rgb = [0, 0, 0];
    /// mid grey
    pub const GREY: Rgb = [128, 128, 128];
    /// light grey
    pub const LIGHT: Rgb = [225, 225, 225];
    /// red
    pub const RED: Rgb = [220, 40, 40];
    /// orange
    pub const ORANGE: Rgb = [245, 150, 30];
    /// yellow
    pub const YELLOW: Rgb = [250, 220, 40];
    /// green
    pub const GREEN: Rgb = [40, 170, 70];
    /// blue
    pub const BLUE: Rgb = [40, 100, 220];
    /// cyan
    pub const CYAN: Rgb = [40, 200, 220];
    /// magenta
    pub const MAGENTA: Rgb = [200, 60, 200];
}

/// Errors of writing a picture.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RasterError {
    /// The file could not be created or written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// the file
        path: String,
        /// why
        source: std::io::Error,
    },
    /// The PNG encoder failed.
    #[error("cannot encode {path}: {source}")]
    Png {
        /// the file
        path: String,
        /// why
        source: png::EncodingError,
    },
}

/// An RGB image, row 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Canvas {
    width: usize,
    height: usize,
    px: Vec<Rgb>,
}

impl Canvas {
    /// A canvas filled with `bg`.
    pub fn new(width: usize, height: usize, bg: Rgb) -> Self {
        Self { width, height, px: vec![bg; width * height] }
    }
    /// width in pixels
    pub fn width(&self) -> usize {
        self.width
    }
    /// height in pixels
    pub fn height(&self) -> usize {
        self.height
    }
    /// The colour at (x, y), if inside.
    pub fn get(&self, x: usize, y: usize) -> Option<Rgb> {
        (x < self.width && y < self.height).then(|| self.px[y * self.width + x])
    }
    /// Sets a pixel; outside is ignored.
    pub fn set(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            self.px[y as usize * self.width + x as usize] = c;
        }
    }
    /// Fills a rectangle.
    pub fn fill_rect(&mut self, x: i64, y: i64, w: i64, h: i64, c: Rgb) {
        for yy in y..y + h {
            for xx in x..x + w {
                self.set(xx, yy, c);
            }
        }
    }
    /// Outlines a rectangle.
    pub fn rect(&mut self, x: i64, y: i64, w: i64, h: i64, c: Rgb) {
        self.line(x as f64, y as f64, (x + w - 1) as f64, y as f64, c, 1);
        self.line(x as f64, (y + h - 1) as f64, (x + w - 1) as f64, (y + h - 1) as f64, c, 1);
        self.line(x as f64, y as f64, x as f64, (y + h - 1) as f64, c, 1);
        self.line((x + w - 1) as f64, y as f64, (x + w - 1) as f64, (y + h - 1) as f64, c, 1);
    }
    /// A line `thickness` pixels wide.
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: Rgb, thickness: i64) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        let h = thickness / 2;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = ((x0 + t * (x1 - x0)).round() as i64, (y0 + t * (y1 - y0)).round() as i64);
            for dy in -h..thickness - h {
                for dx in -h..thickness - h {
                    self.set(x + dx, y + dy, c);
                }
            }
        }
    }
    /// A polyline.
    pub fn polyline(&mut self, pts: &[(f64, f64)], c: Rgb, thickness: i64) {
        for w in pts.windows(2) {
            self.line(w[0].0, w[0].1, w[1].0, w[1].1, c, thickness);
        }
    }
    /// A filled disc.
    pub fn disc(&mut self, cx: f64, cy: f64, r: f64, c: Rgb) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if (dx * dx + dy * dy) as f64 <= r * r {
                    self.set(cx.round() as i64 + dx, cy.round() as i64 + dy, c);
                }
            }
        }
    }
    /// A filled circular sector: radius `r` pixels, centred on bearing `az_deg` (clockwise from
    /// up/north), `width_deg` wide.
    pub fn sector(&mut self, cx: f64, cy: f64, r: f64, az_deg: f64, width_deg: f64, c: Rgb) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let d = ((dx * dx + dy * dy) as f64).sqrt();
                if d > r || d < 1.0 {
                    continue;
                }
                let b = (dx as f64).atan2(-(dy as f64)).to_degrees();
                let diff = (b - az_deg).rem_euclid(360.0);
                let diff = if diff > 180.0 { 360.0 - diff } else { diff };
                if diff <= width_deg / 2.0 {
                    self.set(cx.round() as i64 + dx, cy.round() as i64 + dy, c);
                }
            }
        }
    }
    /// A ring (circle outline) `thickness` wide.
    pub fn ring(&mut self, cx: f64, cy: f64, r: f64, c: Rgb, thickness: f64) {
        let ri = (r + thickness).ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let d = ((dx * dx + dy * dy) as f64).sqrt();
                if d <= r + thickness / 2.0 && d >= r - thickness / 2.0 {
                    self.set(cx.round() as i64 + dx, cy.round() as i64 + dy, c);
                }
            }
        }
    }
    /// Text in the 5x7 font at `scale` pixels per font pixel; returns the width drawn.
    pub fn text(&mut self, x: i64, y: i64, s: &str, c: Rgb, scale: i64) -> i64 {
        let mut cx = x;
        for ch in s.chars() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0x10 >> col) != 0 {
                        self.fill_rect(cx + col * scale, y + row as i64 * scale, scale, scale, c);
                    }
                }
            }
            cx += 6 * scale;
        }
        cx - x
    }
    /// Draws a grid with `scale` pixels per cell at (x, y), colouring each value with `color`.
    pub fn grid<T: Copy>(&mut self, g: &Grid<T>, x: i64, y: i64, scale: i64, color: impl Fn(usize, T) -> Rgb) {
        for r in 0..g.rows() {
            for c in 0..g.cols() {
                let i = r * g.cols() + c;
                let col = color(i, g.at(r, c));
                self.fill_rect(x + c as i64 * scale, y + r as i64 * scale, scale, scale, col);
            }
        }
    }
    /// A horizontal colour-ramp legend with its end labels.
    #[allow(clippy::too_many_arguments)]
    pub fn legend(&mut self, x: i64, y: i64, w: i64, ramp: fn(f64) -> Rgb, lo: &str, hi: &str, title: &str) {
        for k in 0..w {
            let c = ramp(k as f64 / (w - 1).max(1) as f64);
            self.fill_rect(x + k, y, 1, 12, c);
        }
        self.rect(x - 1, y - 1, w + 2, 14, colors::BLACK);
        self.text(x, y + 16, lo, colors::BLACK, 1);
        let hw = 6 * hi.len() as i64;
        self.text(x + w - hw, y + 16, hi, colors::BLACK, 1);
        let tw = 6 * title.len() as i64;
        self.text(x + (w - tw) / 2, y + 16, title, colors::BLACK, 1);
    }
    /// Writes the canvas as an 8-bit RGB PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), RasterError> {
        let name = path.display().to_string();
        let f = std::fs::File::create(path).map_err(|source| RasterError::Io { path: name.clone(), source })?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(f), self.width as u32, self.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|source| RasterError::Png { path: name.clone(), source })?;
        let bytes: Vec<u8> = self.px.iter().flat_map(|p| p.iter().copied()).collect();
        w.write_image_data(&bytes).map_err(|source| RasterError::Png { path: name.clone(), source })?;
        w.finish().map_err(|source| RasterError::Png { path: name, source })
    }
}

/// Linear interpolation between colours.
pub fn mix(a: Rgb, b: Rgb, t: f64) -> Rgb {
    let t = t.clamp(0.0, 1.0);
    [0, 1, 2].map(|i| (a[i] as f64 + (b[i] as f64 - a[i] as f64) * t).round() as u8)
}

fn ramp(stops: &[Rgb], t: f64) -> Rgb {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let n = stops.len() - 1;
    let x = t * n as f64;
    let i = (x.floor() as usize).min(n - 1);
    mix(stops[i], stops[i + 1], x - i as f64)
}

/// A viridis-like ramp (dark blue -> green -> yellow), for coverage quality.
pub fn viridis(t: f64) -> Rgb {
    ramp(&[[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], t)
}

/// A warm ramp (pale -> orange -> dark red), for priorities.
pub fn heat(t: f64) -> Rgb {
    ramp(&[[255, 252, 230], [253, 200, 110], [240, 110, 40], [170, 20, 30]], t)
}

/// A terrain ramp (low dark brown -> high pale sand).
pub fn sand(t: f64) -> Rgb {
    ramp(&[[90, 60, 40], [160, 120, 80], [215, 185, 140], [245, 230, 205]], t)
}

/// Lambertian hillshade of a terrain grid in [0, 1] (sun from the north-west, 45 deg up, heights
/// exaggerated 3 times so rocks show); unknown cells give NaN.
pub fn hillshade(t: &Grid<f32>) -> Vec<f64> {
    let (rows, cols) = (t.rows(), t.cols());
    let s = t.geometry().cell_size;
    let h = |r: isize, c: isize| -> f64 {
        let r = r.clamp(0, rows as isize - 1) as usize;
        let c = c.clamp(0, cols as isize - 1) as usize;
        3.0 * t.at(r, c) as f64
    };
    let (az, alt) = (315f64.to_radians(), 45f64.to_radians());
    let mut out = Vec::with_capacity(rows * cols);
    for r in 0..rows as isize {
        for c in 0..cols as isize {
            let dzdx = (h(r, c + 1) - h(r, c - 1)) / (2.0 * s);
            let dzdy = (h(r - 1, c) - h(r + 1, c)) / (2.0 * s); // north is up (row - 1)
            let slope = (dzdx * dzdx + dzdy * dzdy).sqrt().atan();
            let aspect = dzdy.atan2(-dzdx);
            let shade =
                alt.sin() * slope.cos() + alt.cos() * slope.sin() * (az - std::f64::consts::FRAC_PI_2 - aspect).cos();
            out.push(if shade.is_nan() { f64::NAN } else { shade.clamp(0.0, 1.0) });
        }
    }
    out
}

/// Min and max of the finite values.
pub fn finite_range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if lo > hi { (0.0, 1.0) } else { (lo, hi) }
}

/// The 5x7 glyph of `ch` (rows top to bottom, bit 4 the leftmost column); lowercase is drawn as
/// uppercase, unknown characters as a box.
fn glyph(ch: char) -> [u8; 7] {
    match ch.to_ascii_uppercase() {
        ' ' => [0, 0, 0, 0, 0, 0, 0],
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '.' => [0, 0, 0, 0, 0, 0x0C, 0x0C],
        ',' => [0, 0, 0, 0, 0x0C, 0x04, 0x08],
        ':' => [0, 0x0C, 0x0C, 0, 0x0C, 0x0C, 0],
        '-' => [0, 0, 0, 0x1F, 0, 0, 0],
        '+' => [0, 0x04, 0x04, 0x1F, 0x04, 0x04, 0],
        '=' => [0, 0, 0x1F, 0, 0x1F, 0, 0],
        '/' => [0, 0x01, 0x02, 0x04, 0x08, 0x10, 0],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '_' => [0, 0, 0, 0, 0, 0, 0x1F],
        '>' => [0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08],
        '<' => [0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02],
        _ => [0x1F, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1F],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::GridGeometry;

    #[test]
    fn png_round_trips_through_the_decoder() {
        let mut c = Canvas::new(20, 10, colors::WHITE);
        c.line(0.0, 0.0, 19.0, 9.0, colors::RED, 1);
        c.text(1, 1, "A1", colors::BLACK, 1);
        let dir = std::env::temp_dir().join(format!("covrank-raster-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("t.png");
        c.write_png(&path).expect("written");
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).expect("open")));
        let mut r = dec.read_info().expect("header");
        let mut buf = vec![0; r.output_buffer_size().expect("size")];
        let info = r.next_frame(&mut buf).expect("frame");
        assert_eq!((info.width, info.height), (20, 10));
        assert_eq!(&buf[0..3], &colors::RED);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn hillshade_of_flat_terrain_is_uniform_and_ramps_are_bounded() {
        let g = GridGeometry::new(5, 5, 1.0, 0.0, 5.0).expect("geometry");
        let t = Grid::filled(g, 3.0f32);
        let h = hillshade(&t);
        assert!(h.iter().all(|v| (v - 45f64.to_radians().sin()).abs() < 1e-12));
        let mut c = Canvas::new(41, 41, colors::WHITE);
        c.sector(20.0, 20.0, 15.0, 90.0, 30.0, colors::RED);
        assert_eq!(c.get(30, 20), Some(colors::RED)); // east of the centre
        assert_eq!(c.get(10, 20), Some(colors::WHITE)); // west
        assert_eq!(c.get(20, 10), Some(colors::WHITE)); // north
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(heat(2.0), heat(1.0));
    }
}
