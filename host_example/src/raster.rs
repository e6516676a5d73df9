//! Pixels of the pictures: an RGB image (what plotters' bitmap backend draws on), grids turned
//! into images, colour ramps, hillshading and PNG output (the `png` crate). The axes, legends and
//! text are drawn by [`crate::figure`].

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
    /// Drawing the axes, text or markers failed.
    #[error("cannot draw {path}: {reason}")]
    Draw {
        /// the file
        path: String,
        /// why
        reason: String,
    },
    /// The values to draw do not fit the grid.
    #[error("{path}: {found} viewshed codes for a grid of {expected} cells")]
    Size {
        /// the file
        path: String,
        /// cells of the grid
        expected: usize,
        /// values given
        found: usize,
    },
    /// The bundled font could not be read.
    #[error("the bundled font cannot be read")]
    Font,
    /// The picture would be larger than a PNG (or memory) allows.
    #[error("{path}: a {width} x {height} picture is too large")]
    TooLarge {
        /// the file
        path: String,
        /// width asked for, pixels
        width: u64,
        /// height asked for, pixels
        height: u64,
    },
}

/// An RGB image, row 0 at the top, 3 bytes a pixel (the layout plotters' bitmap backend draws on).
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    width: u32,
    height: u32,
    bytes: Vec<u8>,
}

impl RgbImage {
    /// An image filled with `bg`.
    pub fn new(width: u32, height: u32, bg: Rgb) -> Self {
        let n = width as usize * height as usize;
        Self { width, height, bytes: bg.iter().copied().cycle().take(3 * n).collect() }
    }
    /// width in pixels
    pub fn width(&self) -> u32 {
        self.width
    }
    /// height in pixels
    pub fn height(&self) -> u32 {
        self.height
    }
    /// The colour at (x, y), if inside.
    pub fn get(&self, x: u32, y: u32) -> Option<Rgb> {
        (x < self.width && y < self.height).then(|| {
            let i = 3 * (y as usize * self.width as usize + x as usize);
            [self.bytes[i], self.bytes[i + 1], self.bytes[i + 2]]
        })
    }
    /// Sets a pixel; outside is ignored.
    pub fn set(&mut self, x: u32, y: u32, c: Rgb) {
        if x < self.width && y < self.height {
            let i = 3 * (y as usize * self.width as usize + x as usize);
            self.bytes[i..i + 3].copy_from_slice(&c);
        }
    }
    /// The pixels, row-major RGB.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }
    /// The pixels, row-major RGB, taken.
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }
    /// The pixels, mutable (for a drawing backend).
    pub fn bytes_mut(&mut self) -> &mut [u8] {
        &mut self.bytes
    }
    /// The picture of a grid `width` x `height` pixels, north (row 0) up: each pixel takes the
    /// colour `color(index, value)` of the cell under its centre.
    pub fn of_grid<T: Copy>(g: &Grid<T>, width: u32, height: u32, color: impl Fn(usize, T) -> Rgb) -> Self {
        let (rows, cols) = (g.rows(), g.cols());
        let mut img = Self::new(width, height, colors::WHITE);
        if rows == 0 || cols == 0 {
            return img;
        }
        let cell: Vec<Rgb> = g.data().iter().enumerate().map(|(i, &v)| color(i, v)).collect();
        let col_of: Vec<usize> =
            (0..width as usize).map(|x| ((2 * x + 1) * cols / (2 * width as usize).max(1)).min(cols - 1)).collect();
        let row_bytes = 3 * width as usize;
        for y in 0..height as usize {
            let r = ((2 * y + 1) * rows / (2 * height as usize)).min(rows - 1);
            let line = &mut img.bytes[y * row_bytes..(y + 1) * row_bytes];
            for (x, &c) in col_of.iter().enumerate() {
                line[3 * x..3 * x + 3].copy_from_slice(&cell[r * cols + c]);
            }
        }
        img
    }
    /// Writes the image as an 8-bit RGB PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), RasterError> {
        let name = path.display().to_string();
        let f = std::fs::File::create(path).map_err(|source| RasterError::Io { path: name.clone(), source })?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(f), self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::High);
        let mut w = enc.write_header().map_err(|source| RasterError::Png { path: name.clone(), source })?;
        w.write_image_data(&self.bytes).map_err(|source| RasterError::Png { path: name.clone(), source })?;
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

/// Alpha compositing: `top` with opacity `alpha` over `base`.
pub fn over(base: Rgb, top: Rgb, alpha: f64) -> Rgb {
    mix(base, top, alpha)
}

/// A grey of brightness `shade` in [0, 1] (NaN, an unknown cell, gives mid grey).
pub fn grey(shade: f64) -> Rgb {
    let v = if shade.is_nan() { 0.5 } else { shade.clamp(0.0, 1.0) };
    let g = (40.0 + 215.0 * v).round() as u8;
    [g, g, g]
}

/// Lambertian hillshade of a terrain grid in [0, 1]: sun from the north-west (azimuth 315 deg),
/// 45 deg above the horizon, heights multiplied by `z_factor` (3 makes the rocks of a rover site
/// show; 1 for a DEM at its true relief). Unknown cells and their neighbours give NaN.
pub fn hillshade(t: &Grid<f32>, z_factor: f64) -> Vec<f64> {
    let (rows, cols) = (t.rows(), t.cols());
    let s = t.geometry().cell_size;
    let h = |r: isize, c: isize| -> f64 {
        let r = r.clamp(0, rows as isize - 1) as usize;
        let c = c.clamp(0, cols as isize - 1) as usize;
        z_factor * t.at(r, c) as f64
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::GridGeometry;

    #[test]
    fn png_round_trips_through_the_decoder() {
        let mut img = RgbImage::new(20, 10, colors::WHITE);
        img.set(0, 0, colors::RED);
        img.set(19, 9, colors::BLUE);
        img.set(20, 0, colors::BLACK); // outside: ignored
        let dir = std::env::temp_dir().join(format!("covrank-raster-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("t.png");
        img.write_png(&path).expect("written");
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).expect("open")));
        let mut r = dec.read_info().expect("header");
        let mut buf = vec![0; r.output_buffer_size().expect("size")];
        let info = r.next_frame(&mut buf).expect("frame");
        assert_eq!((info.width, info.height), (20, 10));
        assert_eq!(&buf[0..3], &colors::RED);
        assert_eq!(&buf[buf.len() - 3..], &colors::BLUE);
        assert_eq!(&buf[3..6], &colors::WHITE);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_grid_picture_keeps_north_up_and_each_cell_in_its_block() {
        // 2 rows x 3 columns, 4 pixels a cell: row 0 (north) at the top
        let g = GridGeometry::new(2, 3, 1.0, 0.0, 2.0).expect("geometry");
        let t = Grid::from_vec(g, vec![0u8, 1, 2, 3, 4, 5]).expect("grid");
        let img = RgbImage::of_grid(&t, 12, 8, |i, v| [i as u8, v * 10, 0]);
        assert_eq!((img.width(), img.height()), (12, 8));
        for (x, y, cell) in [(0, 0, 0u8), (11, 0, 2), (4, 3, 1), (0, 4, 3), (11, 7, 5), (7, 7, 4)] {
            assert_eq!(img.get(x, y), Some([cell, cell * 10, 0]), "pixel ({x}, {y})");
        }
        assert_eq!(img.get(12, 0), None);
    }

    #[test]
    fn hillshade_of_flat_terrain_is_uniform_and_ramps_are_bounded() {
        let g = GridGeometry::new(5, 5, 1.0, 0.0, 5.0).expect("geometry");
        let t = Grid::filled(g, 3.0f32);
        let h = hillshade(&t, 3.0);
        assert!(h.iter().all(|v| (v - 45f64.to_radians().sin()).abs() < 1e-12));
        // a slope facing the sun (north-west, heights rising to the south-east) is brighter
        // than one facing away
        let facing_nw = Grid::from_vec(g, (0..25).map(|i| ((i / 5) + (i % 5)) as f32 * 0.3).collect()).expect("grid");
        let facing_se =
            Grid::from_vec(g, (0..25).map(|i| -(((i / 5) + (i % 5)) as f32) * 0.3).collect()).expect("grid");
        assert!(hillshade(&facing_nw, 1.0)[12] > hillshade(&facing_se, 1.0)[12] + 0.3);
        assert!(hillshade(&Grid::filled(g, f32::NAN), 1.0).iter().all(|v| v.is_nan()));
        assert_eq!(grey(f64::NAN), grey(0.5));
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(heat(2.0), heat(1.0));
        assert_eq!(over([0, 0, 0], [200, 100, 50], 0.5), [100, 50, 25]);
    }
}
