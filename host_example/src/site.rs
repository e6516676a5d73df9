//! The built-in demonstration site: true terrain, the a priori map the planner starts from, the
//! scientists' priority map, the instruments and an over-subscribed candidate observation set.
//!
//! The a priori map is the true terrain smoothed (a coarse orbital/descent-image view) and without
//! its rocks, so what the rover sees at each observation corrects it.
//!
//! The simulated rover lives on the true terrain (the synthetic site plus the rocks the map
//! missed); the planner starts from the a priori map (the mapped site smoothed over 3 x 3 cells)
//! and sends the true elevations within r1 after each observation as a terrain patch
//! ([`crate::run`]).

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

/// Errors of building a site from a scenario file or writing one out.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SiteError {
    /// The scenario could not be loaded (file, terrain, priority, ...).
    #[error(transparent)]
    Scenario(#[from] covrank_component::engine::ScenarioError),
    /// A terrain file could not be written.
    #[error(transparent)]
    Terrain(#[from] covrank_component::engine::terrain::TerrainError),
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// the file
        path: String,
        /// why
        source: std::io::Error,
    },
    /// An instrument the host cannot model.
    #[error("instrument {name:?}: {reason}")]
    Instrument {
        /// its name
        name: String,
        /// what is missing
        reason: String,
    },
    /// An observation the host cannot plan.
    #[error("observation {id}: {reason}")]
    Observation {
        /// its id
        id: ObsId,
        /// why
        reason: String,
    },
}

/// Default resource needs of an observation with instrument `ins` (panoramas are long and
/// data-heavy, pointings shorter).
pub fn default_needs(ins: &InstrumentModel) -> ObsNeeds {
    if ins.fov_deg >= 360.0 {
        ObsNeeds { duration_s: 900.0, energy_wh: 12.0, data_mbit: 240.0 }
    } else {
        ObsNeeds { duration_s: 480.0, energy_wh: 7.0, data_mbit: 120.0 }
    }
}

impl Site {
    /// A site from a scenario file: its terrain is the truth, the a priori map the truth smoothed
    /// over 5 x 5 cells (small rocks vanish), its `[[observation]]`s (all `requested`) the
    /// candidates, its `[mission]` the resources (host-only knobs at their defaults).
    pub fn from_scenario(path: &std::path::Path) -> Result<Self, SiteError> {
        use covrank_component::engine::{ObsState, Scenario};
        let sc = Scenario::load(path)?;
        let truth = sc.load_terrain()?;
        let g = *truth.geometry();
        let priority = sc.load_priority(&g)?;
        let mut instruments = Vec::new();
        for s in &sc.instrument {
            let missing = |what: &str| SiteError::Instrument {
                name: s.name.clone(),
                reason: format!("the example host needs r0, r1, q1, r2 and q_spread ({what} missing)"),
            };
            instruments.push(InstrumentModel {
                name: s.name.clone(),
                mast_height: s.mast_height,
                fov_deg: s.fov_deg,
                r0: s.r0.ok_or_else(|| missing("r0"))?,
                r1: s.r1.ok_or_else(|| missing("r1"))?,
                q1: s.q1.ok_or_else(|| missing("q1"))?,
                r2: s.r2.ok_or_else(|| missing("r2"))?,
                q_spread: s.q_spread.ok_or_else(|| missing("q_spread"))?,
            });
        }
        if instruments.is_empty() {
            instruments =
                vec![InstrumentModel::navcam_panorama(), InstrumentModel::pancam(), InstrumentModel::mini_tes()];
        }
        let mut candidates = Vec::new();
        for o in &sc.observation {
            if o.state != ObsState::Requested {
                return Err(SiteError::Observation {
                    id: o.id,
                    reason: format!("is {:?}; the demo plans a fresh mission (all requested)", o.state),
                });
            }
            let k = instruments.iter().position(|i| i.name == o.instrument).ok_or_else(|| SiteError::Observation {
                id: o.id,
                reason: format!("unknown instrument {:?}", o.instrument),
            })?;
            let ins = &instruments[k];
            let d = default_needs(ins);
            let needs = ObsNeeds {
                duration_s: o.duration_s.unwrap_or(d.duration_s),
                energy_wh: o.energy_wh.unwrap_or(d.energy_wh),
                data_mbit: o.data_mbit.unwrap_or(d.data_mbit),
            };
            let pos = Point2::new(o.x, o.y);
            candidates.push(Candidate {
                spec: ObservationSpec {
                    id: o.id,
                    instrument: k as u16,
                    position: pos,
                    azimuth_deg: o.azimuth_deg,
                    cost: o.cost,
                },
                instrument: ins.name.clone(),
                needs,
                science_priority: footprint_priority(&priority, ins, &pos, o.azimuth_deg),
            });
        }
        let centre = g.cell_center(g.rows / 2, g.cols / 2);
        let mission = match &sc.mission {
            Some(m) => MissionConfig {
                battery_wh: m.battery_wh,
                solar_peak_w: m.solar_peak_w,
                day_length_s: m.day_length_s,
                data_capacity_mbit: m.data_capacity_mbit,
                drive_speed_mps: m.drive_speed_mps,
                drive_power_w: m.drive_power_w,
                idle_power_w: m.idle_power_w,
                start_x: m.start_x.unwrap_or(centre.x),
                start_y: m.start_y.unwrap_or(centre.y),
                duration_s: m.duration_s,
                ..MissionConfig::default()
            },
            None => MissionConfig { start_x: centre.x, start_y: centre.y, ..MissionConfig::default() },
        };
        let name = path.file_stem().map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
        Ok(Site { name, a_priori: smooth(&truth, 2), truth, priority, instruments, candidates, mission })
    }

    /// Writes what a `covrank serve` needs for this site into `dir`: `a_priori.f32`,
    /// `priority.f32` (raw little-endian with `.json` sidecars) and `service.toml` (terrain, priority, instruments, no
    /// observations: the host adds them). Returns the scenario path.
    pub fn write_service_scenario(&self, dir: &std::path::Path) -> Result<std::path::PathBuf, SiteError> {
        use std::fmt::Write as _;
        std::fs::create_dir_all(dir).map_err(|source| SiteError::Io { path: dir.display().to_string(), source })?;
        write_raw_f32(&dir.join("a_priori.f32"), &self.a_priori)?;
        write_raw_f32(&dir.join("priority.f32"), &self.priority)?;
        let mut s = String::new();
        let _ = writeln!(s, "# written by `covrank demo` for site {}: the planner's a priori map,", self.name);
        let _ = writeln!(s, "# the priorities and the instruments; the host adds the observations itself.");
        let _ = writeln!(s, "[terrain]\ndem = \"a_priori.f32\"\ndownsample = 1\nheight_frame = \"z_up\"\n");
        let _ = writeln!(s, "[priority]\ngrid = \"priority.f32\"\n");
        for i in &self.instruments {
            let _ = writeln!(
                s,
                "[[instrument]]\nname = \"{}\"\nmast_height = {:?}\nfov_deg = {:?}\nr0 = {:?}\nr1 = {:?}\nq1 = {:?}\nr2 = {:?}\nq_spread = {:?}\n",
                i.name, i.mast_height, i.fov_deg, i.r0, i.r1, i.q1, i.r2, i.q_spread
            );
        }
        let path = dir.join("service.toml");
        std::fs::write(&path, s).map_err(|source| SiteError::Io { path: path.display().to_string(), source })?;
        Ok(path)
    }
}

/// Writes a grid as raw little-endian `.f32` plus a `.json` sidecar (rows, cols, cell size,
/// top-left corner), the layout `terrain::read_raw_f32` reads.
pub fn write_raw_f32(path: &std::path::Path, g: &Grid<f32>) -> Result<(), SiteError> {
    let io = |p: &std::path::Path| {
        let p = p.display().to_string();
        move |source| SiteError::Io { path: p, source }
    };
    let bytes: Vec<u8> = g.data().iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).map_err(io(path))?;
    let geo = g.geometry();
    let sidecar = format!(
        "{{\"rows\": {}, \"cols\": {}, \"cell_size\": {:?}, \"origin_x\": {:?}, \"origin_y\": {:?}, \"dtype\": \"float32\", \"byte_order\": \"little\"}}\n",
        geo.rows, geo.cols, geo.cell_size, geo.origin_x, geo.origin_y
    );
    let side = path.with_extension("json");
    std::fs::write(&side, sidecar).map_err(io(&side))
}

#[cfg(test)]
mod tests {
    use super::*;
    use covrank_component::engine::{EngineConfig, Scenario};

    #[test]
    fn the_builtin_site_is_consistent_and_over_subscribed() {
        let s = builtin(2, SiteSize::Quick);
        assert_eq!(s.truth.geometry(), s.a_priori.geometry());
        assert!(s.priority.data().iter().all(|w| (0.0..=1.0).contains(w)));
        // the truth has rocks the map lacks: it is higher somewhere by tens of centimetres
        let diff = s.truth.data().iter().zip(s.a_priori.data()).map(|(t, a)| t - a).fold(0.0f32, f32::max);
        assert!(diff > 0.2, "largest difference {diff}");
        let total: f64 = s.candidates.iter().map(|c| c.needs.duration_s).sum();
        assert!(total > 1.5 * s.mission.duration_s, "not over-subscribed: {total} s of observations");
        let mut ids: Vec<_> = s.candidates.iter().map(|c| c.id()).collect();
        ids.dedup();
        assert_eq!(ids.len(), s.candidates.len());
    }

    #[test]
    fn the_service_scenario_builds_the_same_engine_inputs() {
        let s = builtin(4, SiteSize::Quick);
        let dir = std::env::temp_dir().join(format!("covrank-site-{}", std::process::id()));
        let path = s.write_service_scenario(&dir).expect("written");
        let sc = Scenario::load(&path).expect("loads");
        assert_eq!(sc.load_terrain().expect("terrain"), s.a_priori);
        let engine = sc.build(&EngineConfig::default()).expect("engine");
        assert_eq!(engine.priority(), &s.priority);
        assert_eq!(engine.instruments().len(), 3);
        std::fs::remove_dir_all(&dir).ok();
    }
}
