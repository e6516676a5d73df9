//! The built-in demonstration site: true terrain, the a priori map the planner starts from, the
//! scientists' priority map, the instruments and an over-subscribed candidate observation set.
//!
//! The a priori map is the true terrain smoothed (a coarse orbital/descent-image view) and without
//! its rocks, so what the rover sees at each observation corrects it.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use covrank_component::engine::math::{bearing_deg, bearing_difference_deg};

use crate::contract::{Grid, GridGeometry, ObsId, ObservationSpec, Point2};
use crate::instrument::InstrumentModel;
use crate::mission::{Candidate, MissionConfig, ObsNeeds};

/// A complete mission setting.
#[derive(Debug, Clone)]
pub struct Site {
    /// short name for reports
    pub name: String,
    /// the terrain as it is (the simulated rover sees this)
    pub truth: Grid<f32>,
    /// the terrain as the planner knows it at the start (smoothed, no rocks)
    pub a_priori: Grid<f32>,
    /// the scientists' weights in [0, 1]
    pub priority: Grid<f32>,
    /// instruments, indexed by `ObservationSpec::instrument`
    pub instruments: Vec<InstrumentModel>,
    /// the candidate observations
    pub candidates: Vec<Candidate>,
    /// resources
    pub mission: MissionConfig,
}

/// Size of the built-in site.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum SiteSize {
    /// 128 x 128 cells of 0.5 m, 60 candidates, a 4 h mission
    Full,
    /// 64 x 64 cells of 0.5 m, 20 candidates, a 1.5 h mission (tests)
    Quick,
}

/// Box blur with radius `k` cells (NaN-aware mean).
pub fn smooth(g: &Grid<f32>, k: usize) -> Grid<f32> {
    let (rows, cols) = (g.rows(), g.cols());
    let mut out = g.clone();
    for r in 0..rows {
        for c in 0..cols {
            let (mut s, mut n) = (0.0f64, 0usize);
            for rr in r.saturating_sub(k)..(r + k + 1).min(rows) {
                for cc in c.saturating_sub(k)..(c + k + 1).min(cols) {
                    let v = g.at(rr, cc);
                    if !v.is_nan() {
                        s += v as f64;
                        n += 1;
                    }
                }
            }
            out.set(r, c, if n > 0 { (s / n as f64) as f32 } else { f32::NAN });
        }
    }
    out
}

struct Crater {
    c: Point2,
    radius: f64,
    depth: f64,
}

/// The built-in site for `seed`.
pub fn builtin(seed: u64, size: SiteSize) -> Site {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (cells, n_obs, duration_s) = match size {
        SiteSize::Full => (128usize, 60usize, 4.0 * 3600.0),
        SiteSize::Quick => (64, 20, 1.5 * 3600.0),
    };
    let cell = 0.5;
    let extent = cells as f64 * cell;
    let geometry = GridGeometry::new(cells, cells, cell, 0.0, extent).expect("built-in geometry is valid");
    // smooth base: a tilt and a few broad hills
    let hills: Vec<(Point2, f64, f64)> = (0..4)
        .map(|_| {
            (
                Point2::new(rng.random_range(0.0..extent), rng.random_range(0.0..extent)),
                rng.random_range(0.8..2.5),
                rng.random_range(0.12..0.25) * extent,
            )
        })
        .collect();
    let craters: Vec<Crater> = (0..(cells / 24).max(2))
        .map(|_| Crater {
            c: Point2::new(rng.random_range(0.15..0.85) * extent, rng.random_range(0.15..0.85) * extent),
            radius: rng.random_range(0.06..0.13) * extent,
            depth: rng.random_range(0.8..1.8),
        })
        .collect();
    let rocks: Vec<(Point2, f64, f64)> = (0..cells * cells / 120)
        .map(|_| {
            (
                Point2::new(rng.random_range(0.0..extent), rng.random_range(0.0..extent)),
                rng.random_range(0.4..1.3),
                rng.random_range(0.3..1.2),
            )
        })
        .collect();
    let mut base = Grid::filled(geometry, 0.0f32);
    let mut truth = Grid::filled(geometry, 0.0f32);
    for r in 0..cells {
        for c in 0..cells {
            let p = geometry.cell_center(r, c);
            let mut h = 0.02 * p.x - 0.01 * p.y;
            for (hc, a, s) in &hills {
                h += a * (-(p - hc).norm_squared() / (2.0 * s * s)).exp();
            }
            for k in &craters {
                let d = (p - k.c).norm() / k.radius;
                if d < 1.0 {
                    h -= k.depth * (1.0 - d * d);
                }
                h += 0.35 * k.depth * (-((d - 1.0) / 0.25).powi(2)).exp();
            }
            base.set(r, c, h as f32);
            let mut rock = 0.0f64;
            for (rc, radius, height) in &rocks {
                let d = (p - rc).norm() / radius;
                if d < 1.0 {
                    rock = rock.max(height * (1.0 - d * d).sqrt());
                }
            }
            truth.set(r, c, (h + rock) as f32);
        }
    }
    let a_priori = smooth(&base, 2);
    // priorities: a low background, crater rims and a few "outcrops" of high interest
    let outcrops: Vec<(Point2, f64)> = (0..3)
        .map(|_| (Point2::new(rng.random_range(0.1..0.9) * extent, rng.random_range(0.1..0.9) * extent), 0.1 * extent))
        .collect();
    let mut priority = Grid::filled(geometry, 0.0f32);
    for r in 0..cells {
        for c in 0..cells {
            let p = geometry.cell_center(r, c);
            let mut w: f64 = 0.2;
            for k in &craters {
                let d = (p - k.c).norm() / k.radius;
                w = w.max(0.9 * (-((d - 1.0) / 0.2).powi(2)).exp());
            }
            for (oc, s) in &outcrops {
                w = w.max((-(p - oc).norm_squared() / (2.0 * s * s)).exp());
            }
            priority.set(r, c, w.clamp(0.0, 1.0) as f32);
        }
    }
    let instruments = vec![InstrumentModel::navcam_panorama(), InstrumentModel::pancam(), InstrumentModel::mini_tes()];
    let interests: Vec<Point2> = craters.iter().map(|k| k.c).chain(outcrops.iter().map(|o| o.0)).collect();
    let margin = 3.0;
    let mut candidates = Vec::with_capacity(n_obs);
    for i in 0..n_obs {
        let kind = match i % 20 {
            0..=7 => 0u16,
            8..=14 => 1,
            _ => 2,
        };
        let pos = Point2::new(rng.random_range(margin..extent - margin), rng.random_range(margin..extent - margin));
        let ins = &instruments[kind as usize];
        let azimuth = if ins.fov_deg >= 360.0 {
            0.0
        } else {
            // point at the nearest feature of interest, roughly
            let target = interests
                .iter()
                .min_by(|a, b| (*a - pos).norm().total_cmp(&(*b - pos).norm()))
                .copied()
                .unwrap_or(Point2::new(extent / 2.0, extent / 2.0));
            (bearing_deg(&pos, &target) + rng.random_range(-25.0..25.0)).rem_euclid(360.0)
        };
        let jitter = rng.random_range(0.8..1.25);
        let needs = match kind {
            0 => ObsNeeds { duration_s: 900.0 * jitter, energy_wh: 12.0 * jitter, data_mbit: 240.0 * jitter },
            1 => ObsNeeds { duration_s: 420.0 * jitter, energy_wh: 6.0 * jitter, data_mbit: 180.0 * jitter },
            _ => ObsNeeds { duration_s: 600.0 * jitter, energy_wh: 9.0 * jitter, data_mbit: 60.0 * jitter },
        };
        let science_priority = footprint_priority(&priority, ins, &pos, azimuth);
        let id = 100 + i as ObsId;
        candidates.push(Candidate {
            spec: ObservationSpec { id, instrument: kind, position: pos, azimuth_deg: azimuth, cost: 1.0 },
            instrument: ins.name.clone(),
            needs,
            science_priority,
        });
    }
    let mission = MissionConfig {
        start_x: margin + 1.0,
        start_y: margin + 1.0,
        duration_s,
        data_capacity_mbit: match size {
            SiteSize::Full => 4000.0,
            SiteSize::Quick => 1500.0,
        },
        ..MissionConfig::default()
    };
    Site {
        name: format!("builtin-{size:?}-seed{seed}").to_lowercase(),
        truth,
        a_priori,
        priority,
        instruments,
        candidates,
        mission,
    }
}

/// Mean priority weight over an instrument's primary footprint (no visibility): the scientists'
/// per-observation priority the priority baseline ranks by.
pub fn footprint_priority(priority: &Grid<f32>, ins: &InstrumentModel, pos: &Point2, azimuth: f64) -> f64 {
    let g = priority.geometry();
    let Some(w) = g.window_within(pos, ins.r1) else { return 0.0 };
    let (mut s, mut n) = (0.0, 0usize);
    for r in w.row0..w.row_end() {
        for c in w.col0..w.col_end() {
            let p = g.cell_center(r, c);
            let d = (p - pos).norm();
            if d <= ins.r0 || d > ins.r1 {
                continue;
            }
            if ins.fov_deg < 360.0 && bearing_difference_deg(bearing_deg(pos, &p), azimuth) > ins.fov_deg / 2.0 {
                continue;
            }
            s += priority.at(r, c) as f64;
            n += 1;
        }
    }
    if n > 0 { s / n as f64 } else { 0.0 }
}
