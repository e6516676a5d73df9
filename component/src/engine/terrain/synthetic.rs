//! A deterministic synthetic planetary site: rolling relief, craters and rocks.
//!
//! A site is named by a spec string, the form a scenario's `terrain.dem` takes:
//!
//! ```text
//! synthetic:KIND[?key=value&key=value...]
//! synthetic:craters?seed=7&size=512&cell=0.5
//! ```
//!
//! | kind | relief | craters | rocks |
//! |---|---|---|---|
//! | `craters` | 4 m | 20 per hectare | 2 per 100 m² |
//! | `rolling` | 4 m | none | none |
//! | `flat` | none | none | none |
//!
//! Keys (each at most once; unknown keys and bad values are errors):
//!
//! * `seed` (u64, default 0): the same spec always gives the same grid (bit for bit on one
//!   platform; the maths is plain f64).
//! * `size` (cells, default 512) for a square site, or `rows` and `cols` (not with `size`);
//!   each 1 ..= 16384.
//! * `cell` (metres, default 0.5, in (0, 10000]): a 512-cell site is 256 m across, rover scale.
//! * `relief` (metres, >= 0): amplitude of the rolling relief (value noise, octaves of 128 m down
//!   to 8 m or two cells, amplitude proportional to wavelength); that layer stays within +-relief.
//! * `craters` (per hectare, >= 0): simple craters, diameters 2 m (or 3 cells, whichever is
//!   larger) to 60 m (or a third of the site), cumulative size-frequency N(>D) ~ D^-1.8, so most
//!   are small and a 256 m site has a few over 20 m. Each has a parabolic bowl of depth 0.2 D and
//!   a raised rim of 0.04 D, both scaled by a random degradation factor in [0.25, 1], and an
//!   ejecta blanket falling off as (r/R)^-3 to 3R.
//! * `rocks` (per 100 m², >= 0): half-ellipsoid bumps 0.3 to 2 m across (N(>D) ~ D^-2.5, many
//!   small ones), 0.3 to 0.6 times as high as wide: tens of centimetres. Rocks narrower than a cell
//!   may fall between cell centres and vanish, as they do in a real DEM of that resolution.
//! * `extra_seed` (u64) and `extra_rocks` (per 100 m², default 0.5 when `extra_seed` is given):
//!   rocks the orbital map missed, 0.5 to 2.5 m across; see [`SyntheticSite::with_extra_rocks`].
//!
//! The site's top-left corner is at (0, rows * cell), so it covers x in [0, cols * cell] and
//! y in [0, rows * cell]. Crater, relief and rock layers use separate random streams, so changing
//! one density does not move the other features.

use std::fmt;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use std::ops::Range;

use super::{SYNTHETIC_PREFIX, TerrainError};
use crate::engine::grid::{Grid, GridGeometry};
use crate::engine::parallel::Workers;

/// Rows of one band of [`SyntheticSite::generate_on`] (the unit of parallel work).
const BAND_ROWS: usize = 32;

/// The kinds of synthetic site (they differ in their default feature densities).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SiteKind {
    /// Rolling relief, craters and rocks: a Mars-like plain.
    Craters,
    /// Rolling relief only.
    Rolling,
    /// A horizontal plane at height 0 (features can still be added by keys).
    Flat,
}

impl SiteKind {
    fn name(self) -> &'static str {
        match self {
            SiteKind::Craters => "craters",
            SiteKind::Rolling => "rolling",
            SiteKind::Flat => "flat",
        }
    }
}

/// Rocks added on top of the mapped site (the "true" terrain a rover meets).
#[derive(Debug, Clone, Copy, PartialEq)]
struct ExtraRocks {
    seed: u64,
    per_100m2: f64,
}

/// A synthetic site; build it with [`SyntheticSite::parse`] (or [`Default`], the `craters` site
/// with seed 0) and make its grid with [`SyntheticSite::generate`]. `Display` gives the
/// canonical spec, which parses back to the same site.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticSite {
    kind: SiteKind,
    seed: u64,
    geometry: GridGeometry,
    relief_m: f64,
    craters_per_ha: f64,
    rocks_per_100m2: f64,
    extra: Option<ExtraRocks>,
}

/// Largest rows or cols.
pub const MAX_SIDE: usize = 16_384;
/// Largest number of craters or rocks (of each layer) a spec may ask for.
pub const MAX_FEATURES: f64 = 5_000_000.0;
/// Default cell size, metres.
pub const DEFAULT_CELL: f64 = 0.5;
/// Default size, cells.
pub const DEFAULT_SIZE: usize = 512;
/// Default density of [`SyntheticSite::with_extra_rocks`], per 100 m².
pub const DEFAULT_EXTRA_ROCKS: f64 = 0.5;

impl Default for SyntheticSite {
    fn default() -> Self {
        Self::parse("synthetic:craters").unwrap_or_else(|_| unreachable!("the default spec is valid"))
    }
}

fn bad(spec: &str, reason: impl fmt::Display) -> TerrainError {
    TerrainError::Parameter(format!("synthetic terrain {spec:?}: {reason}"))
}

impl SyntheticSite {
    /// Parses a spec `synthetic:KIND[?key=value&...]` (see the module documentation).
    pub fn parse(spec: &str) -> Result<Self, TerrainError> {
        let Some(rest) = spec.strip_prefix(SYNTHETIC_PREFIX) else {
            return Err(bad(spec, format!("does not start with {SYNTHETIC_PREFIX:?}")));
        };
        let (kind_name, query) = match rest.split_once('?') {
            Some((k, q)) => (k, Some(q)),
            None => (rest, None),
        };
        let kind = match kind_name {
            "craters" => SiteKind::Craters,
            "rolling" => SiteKind::Rolling,
            "flat" => SiteKind::Flat,
            other => return Err(bad(spec, format!("unknown kind {other:?} (expected craters, rolling or flat)"))),
        };
        let (mut relief, mut craters, mut rocks) = match kind {
            SiteKind::Craters => (4.0, 20.0, 2.0),
            SiteKind::Rolling => (4.0, 0.0, 0.0),
            SiteKind::Flat => (0.0, 0.0, 0.0),
        };
        let (mut seed, mut size, mut rows, mut cols, mut cell) = (0u64, None, None, None, DEFAULT_CELL);
        let (mut extra_seed, mut extra_rocks) = (None, None);
        let mut seen: Vec<&str> = Vec::new();
        for pair in query.into_iter().flat_map(|q| q.split('&')) {
            let Some((key, value)) = pair.split_once('=') else {
                return Err(bad(spec, format!("{pair:?} is not key=value")));
            };
            if seen.contains(&key) {
                return Err(bad(spec, format!("{key} is given twice")));
            }
            seen.push(key);
            let int = |max: u64| -> Result<u64, TerrainError> {
                value
                    .parse::<u64>()
                    .ok()
                    .filter(|&v| v <= max)
                    .ok_or_else(|| bad(spec, format!("{key}={value:?} is not a whole number in 0 ..= {max}")))
            };
            let side = || -> Result<usize, TerrainError> {
                value
                    .parse::<usize>()
                    .ok()
                    .filter(|&v| (1..=MAX_SIDE).contains(&v))
                    .ok_or_else(|| bad(spec, format!("{key}={value:?} is not a whole number in 1 ..= {MAX_SIDE}")))
            };
            let real = |lo_exclusive: bool, max: f64| -> Result<f64, TerrainError> {
                value
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite() && *v <= max && if lo_exclusive { *v > 0.0 } else { *v >= 0.0 })
                    .ok_or_else(|| {
                        let lo = if lo_exclusive { "(0" } else { "[0" };
                        bad(spec, format!("{key}={value:?} is not a number in {lo}, {max}]"))
                    })
            };
            match key {
                "seed" => seed = int(u64::MAX)?,
                "size" => size = Some(side()?),
                "rows" => rows = Some(side()?),
                "cols" => cols = Some(side()?),
                "cell" => cell = real(true, 10_000.0)?,
                "relief" => relief = real(false, 10_000.0)?,
                "craters" => craters = real(false, 10_000.0)?,
                "rocks" => rocks = real(false, 10_000.0)?,
                "extra_seed" => extra_seed = Some(int(u64::MAX)?),
                "extra_rocks" => extra_rocks = Some(real(false, 10_000.0)?),
                other => {
                    return Err(bad(
                        spec,
                        format!(
                            "unknown key {other:?} (expected seed, size, rows, cols, cell, relief, craters, rocks, \
                             extra_seed, extra_rocks)"
                        ),
                    ));
                }
            }
        }
        let (rows, cols) = match (size, rows, cols) {
            (Some(_), Some(_), _) | (Some(_), _, Some(_)) => {
                return Err(bad(spec, "give either size or rows and cols, not both"));
            }
            (Some(s), None, None) => (s, s),
            (None, Some(r), Some(c)) => (r, c),
            (None, None, None) => (DEFAULT_SIZE, DEFAULT_SIZE),
            (None, _, _) => return Err(bad(spec, "rows and cols must be given together")),
        };
        let extra = match (extra_seed, extra_rocks) {
            (Some(seed), density) => Some(ExtraRocks { seed, per_100m2: density.unwrap_or(DEFAULT_EXTRA_ROCKS) }),
            (None, Some(_)) => return Err(bad(spec, "extra_rocks needs extra_seed")),
            (None, None) => None,
        };
        let geometry = GridGeometry::new(rows, cols, cell, 0.0, rows as f64 * cell).map_err(|e| bad(spec, e))?;
        let site = SyntheticSite {
            kind,
            seed,
            geometry,
            relief_m: relief,
            craters_per_ha: craters,
            rocks_per_100m2: rocks,
            extra,
        };
        site.check_counts().map_err(|reason| bad(spec, reason))?;
        Ok(site)
    }

    fn area_m2(&self) -> f64 {
        let g = &self.geometry;
        g.rows as f64 * g.cols as f64 * g.cell_size * g.cell_size
    }

    fn crater_count(&self) -> f64 {
        (self.craters_per_ha * self.area_m2() / 10_000.0).round()
    }

    fn rock_count(&self, per_100m2: f64) -> f64 {
        (per_100m2 * self.area_m2() / 100.0).round()
    }

    fn check_counts(&self) -> Result<(), String> {
        let counts = [
            ("craters", self.crater_count()),
            ("rocks", self.rock_count(self.rocks_per_100m2)),
            ("extra_rocks", self.extra.map_or(0.0, |e| self.rock_count(e.per_100m2))),
        ];
        for (name, n) in counts {
            if n > MAX_FEATURES {
                return Err(format!("{name} gives {n} features on this site, more than the {MAX_FEATURES} allowed"));
            }
        }
        Ok(())
    }

    /// The same site plus rocks the a priori (orbital) map missed, seeded by `seed`
    /// ([`DEFAULT_EXTRA_ROCKS`] per 100 m², 0.5 to 2.5 m across). Every cell of its grid is at
    /// least as high as the map's, and the extra rocks do not move any mapped feature: the
    /// demo's simulated rover drives on this "true" terrain and reports the differences.
    pub fn with_extra_rocks(&self, seed: u64) -> Self {
        let mut s = self.clone();
        s.extra = Some(ExtraRocks { seed, per_100m2: DEFAULT_EXTRA_ROCKS });
        s
    }

    /// The same site without extra rocks (the a priori map of a "true" site).
    pub fn without_extra_rocks(&self) -> Self {
        let mut s = self.clone();
        s.extra = None;
        s
    }

    /// The site's kind.
    pub fn kind(&self) -> SiteKind {
        self.kind
    }
    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// The geometry of [`SyntheticSite::generate`]'s grid.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// Builds the elevation grid (metres, z up, no NaN), on every core
    /// ([`SyntheticSite::generate_on`] with the default [`Workers`]).
    pub fn generate(&self) -> Grid<f32> {
        self.generate_on(&Workers::default())
    }

    /// Builds the elevation grid on `workers`: the same grid bit for bit on any thread count.
    ///
    /// The random streams are drawn first, in the serial order (each layer's features, one
    /// after the other); then bands of rows are computed independently, each cell adding the
    /// relief's octaves and the craters in the same order as a serial sweep would and taking
    /// the rocks' per-cell maximum, so the sums are the serial ones.
    pub fn generate_on(&self, workers: &Workers) -> Grid<f32> {
        let g = self.geometry;
        let octaves = if self.relief_m > 0.0 {
            relief_octaves(&g, self.relief_m, &mut self.rng(self.seed, 1))
        } else {
            Vec::new()
        };
        let n_craters = self.crater_count() as usize;
        let craters = if n_craters > 0 { draw_craters(&g, n_craters, &mut self.rng(self.seed, 2)) } else { Vec::new() };
        let n_rocks = self.rock_count(self.rocks_per_100m2) as usize;
        let extra = self.extra.map(|e| (e, self.rock_count(e.per_100m2) as usize));
        let with_rocks = n_rocks > 0 || extra.is_some_and(|(_, n)| n > 0);
        let mut rocks = Vec::new();
        if with_rocks {
            rocks = draw_rocks(&g, n_rocks, (0.3, 2.0), &mut self.rng(self.seed, 3));
            if let Some((e, n)) = extra {
                // mixing in the site seed keeps two sites' extra rocks apart for the same extra seed
                let mixed = e.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ self.seed;
                rocks.extend(draw_rocks(&g, n, (0.5, 2.5), &mut self.rng(mixed, 4)));
            }
        }
        let mut data = vec![0.0f32; g.len()];
        let band = BAND_ROWS.min(g.rows).max(1);
        workers.for_each_chunk(&mut data, band * g.cols, |i, out| {
            let rows = i * band..(i * band + out.len() / g.cols);
            let mut z = vec![0.0f64; out.len()];
            add_relief(&mut z, &g, rows.clone(), &octaves);
            add_craters(&mut z, &g, rows.clone(), &craters);
            if with_rocks {
                let mut layer = vec![0.0f64; out.len()];
                add_rocks(&mut layer, &g, rows, &rocks);
                for (v, r) in z.iter_mut().zip(&layer) {
                    *v += r;
                }
            }
            for (o, v) in out.iter_mut().zip(z) {
                *o = v as f32;
            }
        });
        Grid::from_vec(g, data).unwrap_or_else(|_| unreachable!("the data has rows x cols values"))
    }

    fn rng(&self, seed: u64, stream: u64) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        rng
    }
}

impl fmt::Display for SyntheticSite {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let g = &self.geometry;
        write!(
            f,
            "{SYNTHETIC_PREFIX}{}?seed={}&rows={}&cols={}&cell={}&relief={}&craters={}&rocks={}",
            self.kind.name(),
            self.seed,
            g.rows,
            g.cols,
            g.cell_size,
            self.relief_m,
            self.craters_per_ha,
            self.rocks_per_100m2
        )?;
        if let Some(e) = self.extra {
            write!(f, "&extra_seed={}&extra_rocks={}", e.seed, e.per_100m2)?;
        }
        Ok(())
    }
}

/// Quintic smoothstep (C2 continuous value-noise interpolation).
fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// SplitMix64's finaliser: a well-mixed 64-bit hash.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Value noise in [-1, 1] on a lattice of spacing `wavelength` metres, rotated by a random angle
/// (so the octaves' lattices do not line up into a visible grid). Lattice values are hashed from
/// the lattice coordinates, so nothing is stored and any site size costs no memory.
struct ValueNoise {
    key: u64,
    wavelength: f64,
    cos: f64,
    sin: f64,
    offset: (f64, f64),
}

impl ValueNoise {
    fn new(wavelength: f64, rng: &mut ChaCha8Rng) -> Self {
        let angle = rng.random::<f64>() * std::f64::consts::TAU;
        let offset = (rng.random::<f64>() * wavelength, rng.random::<f64>() * wavelength);
        ValueNoise { key: rng.random(), wavelength, cos: angle.cos(), sin: angle.sin(), offset }
    }

    fn lattice(&self, i: i64, j: i64) -> f64 {
        let h = mix(self.key ^ mix((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (j as u64)));
        (h >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
    }

    /// Noise at (x, y) metres.
    fn at(&self, x: f64, y: f64) -> f64 {
        let fx = (self.cos * x - self.sin * y + self.offset.0) / self.wavelength;
        let fy = (self.sin * x + self.cos * y + self.offset.1) / self.wavelength;
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fade(fx - x0), fade(fy - y0));
        let (i, j) = (x0 as i64, y0 as i64);
        let a = self.lattice(i, j) + (self.lattice(i + 1, j) - self.lattice(i, j)) * tx;
        let b = self.lattice(i, j + 1) + (self.lattice(i + 1, j + 1) - self.lattice(i, j + 1)) * tx;
        a + (b - a) * ty
    }
}

/// Octaves of 128, 64, 32, 16 and 8 m (those at least two cells long), amplitude proportional to
/// wavelength, summing to `relief`: (amplitude, noise) each, drawn in order.
fn relief_octaves(g: &GridGeometry, relief: f64, rng: &mut ChaCha8Rng) -> Vec<(f64, ValueNoise)> {
    let wavelengths: Vec<f64> =
        [128.0, 64.0, 32.0, 16.0, 8.0].into_iter().filter(|&l| l >= 2.0 * g.cell_size).collect();
    // a coarse grid keeps one octave at its own scale
    let wavelengths = if wavelengths.is_empty() { vec![2.0 * g.cell_size] } else { wavelengths };
    let total: f64 = wavelengths.iter().sum();
    wavelengths.into_iter().map(|l| (relief * l / total, ValueNoise::new(l, rng))).collect()
}

/// Adds the relief's octaves, in order, to the cells of `rows` (`z` holds those rows).
fn add_relief(z: &mut [f64], g: &GridGeometry, rows: Range<usize>, octaves: &[(f64, ValueNoise)]) {
    if octaves.is_empty() {
        return;
    }
    let h = g.rows as f64 * g.cell_size;
    for (i, r) in rows.enumerate() {
        let y = h - (r as f64 + 0.5) * g.cell_size;
        for c in 0..g.cols {
            let x = (c as f64 + 0.5) * g.cell_size;
            let v = &mut z[i * g.cols + c];
            for (amp, noise) in octaves {
                *v += amp * noise.at(x, y);
            }
        }
    }
}

/// A diameter from a truncated power law N(>D) ~ D^-b on [lo, hi].
fn power_law(rng: &mut ChaCha8Rng, lo: f64, hi: f64, b: f64) -> f64 {
    if hi <= lo {
        return lo;
    }
    let u: f64 = rng.random();
    let tail = (lo / hi).powf(b);
    lo * (1.0 - u * (1.0 - tail)).powf(-1.0 / b)
}

/// Calls `f(index, dx, dy)` for every cell of `rows` whose centre is within `radius` of (cx,
/// cy) (site metres from the south-west corner); `index` counts from the first cell of `rows`.
fn for_cells_within(
    g: &GridGeometry,
    rows: &Range<usize>,
    cx: f64,
    cy: f64,
    radius: f64,
    mut f: impl FnMut(usize, f64, f64),
) {
    let s = g.cell_size;
    let h = g.rows as f64 * s;
    // columns: centre x = (c + 0.5) s; rows: centre y = h - (r + 0.5) s
    let c_lo = ((cx - radius) / s - 0.5).ceil().max(0.0);
    let c_hi = ((cx + radius) / s - 0.5).floor().min(g.cols as f64 - 1.0);
    let r_lo = ((h - cy - radius) / s - 0.5).ceil().max(0.0);
    let r_hi = ((h - cy + radius) / s - 0.5).floor().min(g.rows as f64 - 1.0);
    if c_lo > c_hi || r_lo > r_hi {
        return;
    }
    let (r_lo, r_hi) = ((r_lo as usize).max(rows.start), (r_hi as usize).min(rows.end.saturating_sub(1)));
    if rows.is_empty() || r_lo > r_hi {
        return;
    }
    for r in r_lo..=r_hi {
        let dy = h - (r as f64 + 0.5) * s - cy;
        for c in c_lo as usize..=c_hi as usize {
            let dx = (c as f64 + 0.5) * s - cx;
            if dx * dx + dy * dy <= radius * radius {
                f((r - rows.start) * g.cols + c, dx, dy);
            }
        }
    }
}

/// One crater: centre, radius, bowl depth and rim height, metres.
#[derive(Debug, Clone, Copy)]
struct Crater {
    cx: f64,
    cy: f64,
    radius: f64,
    depth: f64,
    rim: f64,
}

/// Ejecta reach this many crater radii.
const CRATER_CUTOFF: f64 = 3.0;

fn draw_craters(g: &GridGeometry, n: usize, rng: &mut ChaCha8Rng) -> Vec<Crater> {
    let (w, h) = (g.cols as f64 * g.cell_size, g.rows as f64 * g.cell_size);
    let d_min = (2.0f64).max(3.0 * g.cell_size);
    let d_max = 60.0f64.min(w.min(h) / 3.0).max(d_min);
    (0..n)
        .map(|_| {
            let d = power_law(rng, d_min, d_max, 1.8);
            let (cx, cy) = (rng.random::<f64>() * w, rng.random::<f64>() * h);
            let fresh: f64 = rng.random_range(0.25..=1.0);
            Crater { cx, cy, radius: 0.5 * d, depth: 0.2 * d * fresh, rim: 0.04 * d * fresh }
        })
        .collect()
}

/// Adds the craters, in order, to the cells of `rows` (`z` holds those rows).
fn add_craters(z: &mut [f64], g: &GridGeometry, rows: Range<usize>, craters: &[Crater]) {
    let tail = CRATER_CUTOFF.powi(-3);
    for k in craters {
        let (depth, rim, radius) = (k.depth, k.rim, k.radius);
        for_cells_within(g, &rows, k.cx, k.cy, CRATER_CUTOFF * radius, |i, dx, dy| {
            let x = (dx * dx + dy * dy).sqrt() / radius;
            z[i] += if x < 1.0 { -depth + (depth + rim) * x * x } else { rim * (x.powi(-3) - tail) / (1.0 - tail) };
        });
    }
}

/// One rock: centre, radius and height, metres.
#[derive(Debug, Clone, Copy)]
struct Rock {
    cx: f64,
    cy: f64,
    radius: f64,
    height: f64,
}

fn draw_rocks(g: &GridGeometry, n: usize, diameters: (f64, f64), rng: &mut ChaCha8Rng) -> Vec<Rock> {
    let (w, h) = (g.cols as f64 * g.cell_size, g.rows as f64 * g.cell_size);
    (0..n)
        .map(|_| {
            let d = power_law(rng, diameters.0, diameters.1, 2.5);
            let (cx, cy) = (rng.random::<f64>() * w, rng.random::<f64>() * h);
            let height = d * rng.random_range(0.3..=0.6);
            Rock { cx, cy, radius: 0.5 * d, height }
        })
        .collect()
}

/// Rocks as half-ellipsoids into `layer` over the cells of `rows` (per-cell max, so overlapping
/// rocks do not stack).
fn add_rocks(layer: &mut [f64], g: &GridGeometry, rows: Range<usize>, rocks: &[Rock]) {
    for k in rocks {
        let (height, radius) = (k.height, k.radius);
        for_cells_within(g, &rows, k.cx, k.cy, radius, |i, dx, dy| {
            let t = 1.0 - (dx * dx + dy * dy) / (radius * radius);
            let v = height * t.max(0.0).sqrt();
            if v > layer[i] {
                layer[i] = v;
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn site(spec: &str) -> SyntheticSite {
        SyntheticSite::parse(spec).expect(spec)
    }

    #[test]
    fn the_same_spec_gives_the_same_grid_and_seeds_differ() {
        let a = site("synthetic:craters?seed=7&size=128&cell=0.5").generate();
        let b = site("synthetic:craters?cell=0.5&size=128&seed=7").generate();
        assert!(a.data().iter().zip(b.data()).all(|(x, y)| x.to_bits() == y.to_bits()));
        let c = site("synthetic:craters?seed=8&size=128&cell=0.5").generate();
        let differ = a.data().iter().zip(c.data()).filter(|(x, y)| x != y).count();
        assert!(differ > a.data().len() / 2, "only {differ} cells differ");
    }

    /// FNV-1a over the bits of the grid's values.
    fn digest(g: &Grid<f32>) -> u64 {
        g.data()
            .iter()
            .fold(0xcbf2_9ce4_8422_2325u64, |h, v| (h ^ u64::from(v.to_bits())).wrapping_mul(0x100_0000_01b3))
    }

    #[test]
    fn any_thread_count_gives_the_serial_grid() {
        // The digests of the grids of the serial generator (one sweep per layer over the whole
        // site), from before generation ran in bands: the bands changed no bit.
        let cases = [
            ("synthetic:craters?seed=7&size=300&cell=0.5", 0x4f4b_023c_cc1e_51e6u64),
            ("synthetic:craters?seed=3&rows=77&cols=130&cell=0.25&extra_seed=5", 0xa6be_c87a_c837_d9ca),
            ("synthetic:rolling?seed=1&size=64&cell=3", 0x1ef7_a5fb_3473_3256),
            ("synthetic:flat?size=40&rocks=3&craters=40", 0x69a1_5959_7bb3_1d60),
        ];
        let pools = [
            Workers::serial(),
            Workers::new(crate::engine::Threads::count(2)),
            Workers::new(crate::engine::Threads::count(3)),
        ];
        for (spec, expected) in cases {
            for w in &pools {
                let g = site(spec).generate_on(w);
                assert_eq!(digest(&g), expected, "{spec} on {} threads", w.threads());
            }
        }
    }

    #[test]
    fn defaults_are_a_rover_scale_site() {
        let s = SyntheticSite::default();
        let g = s.geometry();
        assert_eq!((g.rows, g.cols, g.cell_size, g.origin_x, g.origin_y), (512, 512, 0.5, 0.0, 256.0));
        assert_eq!(s.kind(), SiteKind::Craters);
        assert_eq!(s.seed(), 0);
        assert_eq!(s, site("synthetic:craters?seed=0&size=512&cell=0.5"));
    }

    #[test]
    fn values_are_sane() {
        let s = site("synthetic:craters?seed=1&size=256&cell=0.5");
        let g = s.generate();
        assert_eq!(g.geometry(), s.geometry());
        assert!(g.data().iter().all(|v| v.is_finite()));
        let (lo, hi) = g.data().iter().fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        // relief +-4 m, craters up to 60 m wide (<= 12 m deep, rims <= 2.4 m), rocks <= 1.2 m
        assert!(lo > -30.0 && hi < 20.0, "range {lo} .. {hi}");
        assert!(hi - lo > 1.0, "a crater site is not flat: range {lo} .. {hi}");

        let rolling = site("synthetic:rolling?seed=1&size=256&cell=0.5&relief=3").generate();
        assert!(rolling.data().iter().all(|v| v.abs() <= 3.0), "relief stays within its amplitude");
        let flat = site("synthetic:flat?size=16").generate();
        assert!(flat.data().iter().all(|&v| v == 0.0));
    }

    #[test]
    fn craters_dig_below_the_relief_and_rocks_only_raise_it() {
        let base = "synthetic:craters?seed=4&size=256&cell=0.5";
        let relief_only = site(&format!("{base}&craters=0&rocks=0")).generate();
        let no_rocks = site(&format!("{base}&rocks=0")).generate();
        let full = site(base).generate();
        // craters: bowls below the relief somewhere, and rims above it
        let deeper = relief_only.data().iter().zip(no_rocks.data()).filter(|(r, c)| **c < **r - 0.1).count();
        let higher = relief_only.data().iter().zip(no_rocks.data()).filter(|(r, c)| **c > **r + 0.01).count();
        assert!(deeper > 0 && higher > 0, "deeper {deeper}, higher {higher}");
        // rocks: never lower, at most 2 m * 0.6 = 1.2 m higher, and present
        let mut raised = 0;
        for (n, f) in no_rocks.data().iter().zip(full.data()) {
            let d = f - n;
            assert!((-1e-4..=1.2 + 1e-4).contains(&d), "rock bump {d}");
            if d > 0.05 {
                raised += 1;
            }
        }
        assert!(raised > 100, "only {raised} cells carry a rock");
    }

    #[test]
    fn extra_rocks_raise_the_true_terrain_without_moving_the_map() {
        let map = site("synthetic:craters?seed=9&size=128&cell=0.5");
        let truth = map.with_extra_rocks(42);
        assert_eq!(truth.without_extra_rocks(), map);
        let (m, t) = (map.generate(), truth.generate());
        let mut changed = 0;
        for (a, b) in m.data().iter().zip(t.data()) {
            assert!(b >= a, "truth {b} below map {a}");
            assert!(b - a <= 2.5 * 0.6 + 1e-4, "extra rock taller than allowed: {}", b - a);
            if b > a {
                changed += 1;
            }
        }
        assert!(changed > 20, "only {changed} cells changed");
        assert_ne!(t.data(), truth.without_extra_rocks().with_extra_rocks(43).generate().data());
        // the spec form is the same site
        let spec = truth.to_string();
        assert!(spec.contains("extra_seed=42"), "{spec}");
        assert_eq!(site(&spec), truth);
        assert_eq!(site("synthetic:craters?seed=9&size=128&extra_seed=42").generate().data(), t.data());
    }

    #[test]
    fn display_round_trips() {
        for spec in [
            "synthetic:craters?seed=18446744073709551615&rows=3&cols=70&cell=0.1",
            "synthetic:rolling?relief=0.75&rocks=1.5",
            "synthetic:flat?size=9&craters=3.25&extra_seed=1&extra_rocks=2",
        ] {
            let s = site(spec);
            assert_eq!(site(&s.to_string()), s, "{spec} -> {s}");
        }
    }

    #[test]
    fn bad_specs_are_refused_with_the_reason() {
        let cases = [
            ("craters?seed=1", "does not start with"),
            ("synthetic:mountains", "unknown kind \"mountains\""),
            ("synthetic:craters?sede=1", "unknown key \"sede\""),
            ("synthetic:craters?seed=-1", "seed=\"-1\""),
            ("synthetic:craters?seed=1&seed=2", "seed is given twice"),
            ("synthetic:craters?seed", "\"seed\" is not key=value"),
            ("synthetic:craters?", "\"\" is not key=value"),
            ("synthetic:craters?size=0", "size=\"0\""),
            ("synthetic:craters?size=16385", "size=\"16385\""),
            ("synthetic:craters?size=12x", "size=\"12x\""),
            ("synthetic:craters?cell=0", "cell=\"0\""),
            ("synthetic:craters?cell=nan", "cell=\"nan\""),
            ("synthetic:craters?cell=inf", "cell=\"inf\""),
            ("synthetic:craters?relief=-1", "relief=\"-1\""),
            ("synthetic:craters?rocks=", "rocks=\"\""),
            ("synthetic:craters?size=4&rows=4", "either size or rows and cols"),
            ("synthetic:craters?rows=4", "rows and cols must be given together"),
            ("synthetic:craters?extra_rocks=1", "extra_rocks needs extra_seed"),
            ("synthetic:craters?size=16384&cell=100&rocks=10000", "more than the"),
        ];
        for (spec, needle) in cases {
            let err = SyntheticSite::parse(spec).expect_err(spec);
            assert!(matches!(err, TerrainError::Parameter(_)), "{err:?}");
            assert!(err.to_string().contains(needle), "{spec}: expected {needle:?} in {err}");
        }
    }
}
