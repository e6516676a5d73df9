//! The built-in demonstration site: true terrain, the a priori map the planner starts from, the
//! scientists' priority map, the instruments and an over-subscribed candidate observation set.
//!
//! The a priori map is the true terrain smoothed (a coarse orbital/descent-image view) and without
//! its rocks, so what the rover sees at each observation corrects it.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use covrank_component::engine::math::{bearing_deg, bearing_difference_deg};

use covrank_component::engine::terrain::synthetic::SyntheticSite;

use crate::contract::{Grid, ObsId, ObservationSpec, Point2};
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

/// Steepness of a terrain grid at each cell (gradient magnitude, central differences).
fn slope(t: &Grid<f32>) -> Vec<f64> {
    let (rows, cols) = (t.rows(), t.cols());
    let s = t.geometry().cell_size;
    let h = |r: usize, c: usize| t.at(r.min(rows - 1), c.min(cols - 1)) as f64;
    let mut out = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        for c in 0..cols {
            let dx = (h(r, c + 1) - h(r, c.saturating_sub(1))) / (2.0 * s);
            let dy = (h(r + 1, c) - h(r.saturating_sub(1), c)) / (2.0 * s);
            out.push((dx * dx + dy * dy).sqrt());
        }
    }
    out
}

/// The built-in site for `seed`: the terrain helper's synthetic crater plain
/// (`synthetic:craters?seed=S&size=N&cell=0.5`); the truth adds the rocks the orbital map missed
/// ([`SyntheticSite::with_extra_rocks`]) and the a priori map is the mapped site smoothed over
/// 3 x 3 cells.
pub fn builtin(seed: u64, size: SiteSize) -> Site {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (cells, n_obs, duration_s) = match size {
        SiteSize::Full => (128usize, 60usize, 4.0 * 3600.0),
        SiteSize::Quick => (64, 20, 1.5 * 3600.0),
    };
    let spec = format!("synthetic:craters?seed={seed}&size={cells}&cell=0.5");
    let mapped = SyntheticSite::parse(&spec).expect("the built-in synthetic spec is valid");
    let truth = mapped.with_extra_rocks(seed.wrapping_mul(7919).wrapping_add(13)).generate();
    let a_priori = smooth(&mapped.generate(), 1);
    let geometry = *truth.geometry();
    let extent = cells as f64 * geometry.cell_size;
    // priorities: a low background, steep ground (crater walls, rims) and a few "outcrops"
    let outcrops: Vec<(Point2, f64)> = (0..3)
        .map(|_| (Point2::new(rng.random_range(0.1..0.9) * extent, rng.random_range(0.1..0.9) * extent), 0.1 * extent))
        .collect();
    let steep = slope(&a_priori);
    let mut priority = Grid::filled(geometry, 0.0f32);
    for r in 0..cells {
        for c in 0..cells {
            let p = geometry.cell_center(r, c);
            let mut w: f64 = 0.15;
            w = w.max((steep[r * cells + c] / 0.35).min(0.8));
            for (oc, s) in &outcrops {
                w = w.max((-(p - oc).norm_squared() / (2.0 * s * s)).exp());
            }
            priority.set(r, c, w.clamp(0.0, 1.0) as f32);
        }
    }
    let instruments = vec![InstrumentModel::navcam_panorama(), InstrumentModel::pancam(), InstrumentModel::mini_tes()];
    let interests: Vec<Point2> = outcrops.iter().map(|o| o.0).collect();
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
