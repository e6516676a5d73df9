//! The scenario file (documented in the repository's `docs/scenario.md`): terrain, priority,
//! instruments and observations, TOML or JSON by extension, unknown keys an error, paths
//! relative to the scenario file. A priority grid must lie exactly on the DEM's grid: the same
//! rows, columns, cell size and origin (a grid shifted by any offset is refused, not used
//! shifted).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::coverage_engine::{CoverageEngine, Event, ObsId, ObservationSpec};
use super::error::{BuildError, EventError};
use super::grid::{Grid, GridGeometry};
use super::instrument::{Instrument, InstrumentError, InstrumentSpec};
use super::lifecycle::ObsState;
use super::math::{Point2, Real};
use super::parallel::{Threads, Workers};
use super::priority::{self, PriorityError, PriorityRegion};
use super::ranking::EngineConfig;
use super::terrain::synthetic::SyntheticSite;
use super::terrain::{self, HeightFrame, TerrainError};

/// Errors of scenario loading and building; each names the file, table or observation.
///
/// Each message includes its cause's, so the causes are not also exposed as
/// [`source`](std::error::Error::source) (an error chain would print them twice).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The scenario file could not be read.
    #[error("cannot read scenario {path}: {source}")]
    Io {
        /// the file
        path: PathBuf,
        /// why
        source: std::io::Error,
    },
    /// The file is not valid TOML/JSON for a scenario (unknown keys included).
    #[error("scenario {origin}: {message}")]
    Parse {
        /// the file (or `<string>`)
        origin: String,
        /// the parser's message
        message: String,
    },
    /// The extension is neither .toml nor .json.
    #[error("scenario {0}: unsupported extension (expected .toml or .json)")]
    UnsupportedExtension(PathBuf),
    /// The terrain could not be loaded.
    #[error("scenario terrain: {0}")]
    Terrain(TerrainError),
    /// The priority is not usable.
    #[error("scenario priority: {0}")]
    Priority(PriorityError),
    /// The priority grid's file does not lie on the DEM's grid (rows, columns, cell size, origin).
    #[error(
        "scenario priority grid {file}: {} is not the DEM's grid, {}; a priority grid must have the DEM's rows, \
         columns, cell size and top-left corner",
        describe(.found),
        describe(.expected)
    )]
    PriorityGeometry {
        /// the grid file, as the scenario names it
        file: String,
        /// the DEM's geometry (after downsampling)
        expected: GridGeometry,
        /// the priority grid's geometry (after the same downsampling)
        found: GridGeometry,
    },
    /// An instrument table is not valid.
    #[error("scenario instrument: {0}")]
    Instrument(InstrumentError),
    /// Two instruments share a name.
    #[error("scenario: instrument name {0:?} appears twice")]
    DuplicateInstrument(String),
    /// An observation names an instrument that does not exist.
    #[error("scenario observation {id}: unknown instrument {name:?}")]
    UnknownInstrument {
        /// observation id
        id: ObsId,
        /// the name given
        name: String,
    },
    /// An observation was refused by the engine.
    #[error("scenario observation {id}: {reason}")]
    Observation {
        /// observation id
        id: ObsId,
        /// the engine's reason
        reason: EventError,
    },
    /// The engine refused the terrain, priority or instruments.
    #[error("scenario: {0}")]
    Engine(BuildError),
}

impl From<TerrainError> for ScenarioError {
    fn from(e: TerrainError) -> Self {
        ScenarioError::Terrain(e)
    }
}

impl From<PriorityError> for ScenarioError {
    fn from(e: PriorityError) -> Self {
        ScenarioError::Priority(e)
    }
}

impl From<InstrumentError> for ScenarioError {
    fn from(e: InstrumentError) -> Self {
        ScenarioError::Instrument(e)
    }
}

/// `[terrain]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainSection {
    /// a DEM path (relative to the scenario file) or `synthetic:...`
    pub dem: String,
    /// integer downsampling factor k (default 1)
    #[serde(default = "one")]
    pub downsample: usize,
    /// sign convention of the DEM's heights (default z_up)
    #[serde(default)]
    pub height_frame: HeightFrame,
}

fn one() -> usize {
    1
}

/// `[priority]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PrioritySection {
    /// a weight grid with the DEM's geometry (downsampled with it)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<String>,
    /// rectangles painted over `default`, later ones winning
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub regions: Vec<PriorityRegion>,
    /// weight outside the regions (default 1)
    #[serde(default = "one_f32")]
    pub default: f32,
}

fn one_f32() -> f32 {
    1.0
}
fn one_f64() -> f64 {
    1.0
}

/// One `[[observation]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationEntry {
    /// unique id
    pub id: ObsId,
    /// instrument name
    pub instrument: String,
    /// map x, metres
    pub x: Real,
    /// map y, metres
    pub y: Real,
    /// FOV centre, degrees clockwise from north (default 0)
    #[serde(default)]
    pub azimuth_deg: Real,
    /// initial state (default requested)
    #[serde(default = "requested")]
    pub state: ObsState,
    /// cost (default 1)
    #[serde(default = "one_f64")]
    pub cost: Real,
    /// host-side resource need, seconds (ignored by the engine)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<Real>,
    /// host-side resource need, watt-hours (ignored by the engine)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy_wh: Option<Real>,
    /// host-side resource need, megabits (ignored by the engine)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data_mbit: Option<Real>,
}

fn requested() -> ObsState {
    ObsState::Requested
}

/// `[mission]`: plain data for the example host; the engine ignores it. Every field is
/// optional; the defaults are MER-like.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Mission {
    /// usable battery energy, Wh (default 600: MER's two 8 Ah Li-ion batteries at ~28 V, with margin)
    pub battery_wh: Real,
    /// solar array peak output, W (default 140, MER early mission)
    pub solar_peak_w: Real,
    /// length of a day, s (default 88 775, a sol)
    pub day_length_s: Real,
    /// onboard data capacity per downlink cycle, Mbit (default 200)
    pub data_capacity_mbit: Real,
    /// driving speed, m/s (default 0.05)
    pub drive_speed_mps: Real,
    /// power while driving, W (default 100)
    pub drive_power_w: Real,
    /// power while idle, W (default 20)
    pub idle_power_w: Real,
    /// start position x, metres (default: centre of the working grid)
    pub start_x: Option<Real>,
    /// start position y, metres (default: centre of the working grid)
    pub start_y: Option<Real>,
    /// mission length, s (default one sol, 88 775)
    pub duration_s: Real,
}

impl Default for Mission {
    fn default() -> Self {
        Self {
            battery_wh: 600.0,
            solar_peak_w: 140.0,
            day_length_s: 88_775.0,
            data_capacity_mbit: 200.0,
            drive_speed_mps: 0.05,
            drive_power_w: 100.0,
            idle_power_w: 20.0,
            start_x: None,
            start_y: None,
            duration_s: 88_775.0,
        }
    }
}

/// A parsed scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// `[terrain]`
    pub terrain: TerrainSection,
    /// `[priority]` (default weight 1 everywhere)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub priority: Option<PrioritySection>,
    /// `[[instrument]]` (the shipped defaults when empty)
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub instrument: Vec<InstrumentSpec>,
    /// `[[observation]]`
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub observation: Vec<ObservationEntry>,
    /// `[mission]`
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission: Option<Mission>,
    /// directory relative paths are resolved against (the scenario file's)
    #[serde(skip)]
    pub base_dir: PathBuf,
}

impl Scenario {
    /// Reads a `.toml` or `.json` scenario.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io { path: path.into(), source: e })?;
        let origin = path.display().to_string();
        let mut s = match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("toml") => Self::parse_toml(&text, &origin)?,
            Some("json") => Self::parse_json(&text, &origin)?,
            _ => return Err(ScenarioError::UnsupportedExtension(path.into())),
        };
        s.base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(s)
    }

    fn parse_toml(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        toml::from_str(text).map_err(|e| ScenarioError::Parse { origin: origin.into(), message: e.to_string() })
    }

    fn parse_json(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        serde_json::from_str(text).map_err(|e| ScenarioError::Parse { origin: origin.into(), message: e.to_string() })
    }

    /// Parses TOML text (relative paths resolve against the current directory).
    pub fn from_toml_str(text: &str) -> Result<Self, ScenarioError> {
        Self::parse_toml(text, "<string>")
    }

    /// Parses JSON text (relative paths resolve against the current directory).
    pub fn from_json_str(text: &str) -> Result<Self, ScenarioError> {
        Self::parse_json(text, "<string>")
    }

    /// The instruments: the file's tables, or the shipped defaults when it lists none.
    pub fn instruments(&self) -> Result<Vec<Instrument>, ScenarioError> {
        if self.instrument.is_empty() {
            return Ok(Instrument::defaults());
        }
        let mut out: Vec<Instrument> = Vec::with_capacity(self.instrument.len());
        for spec in &self.instrument {
            let i = spec.build()?;
            if out.iter().any(|o| o.name == i.name) {
                return Err(ScenarioError::DuplicateInstrument(i.name));
            }
            out.push(i);
        }
        Ok(out)
    }

    /// The working-grid terrain: the DEM in the map frame (z up), downsampled by k.
    pub fn load_terrain(&self) -> Result<Grid<f32>, ScenarioError> {
        self.load_terrain_on(&Workers::default())
    }

    /// [`Self::load_terrain`] with a synthetic site generated on `workers` (the same grid on
    /// any thread count).
    pub fn load_terrain_on(&self, workers: &Workers) -> Result<Grid<f32>, ScenarioError> {
        let dem = &self.terrain.dem;
        let mut dem = if dem.starts_with(terrain::SYNTHETIC_PREFIX) {
            let site = SyntheticSite::parse(dem)?;
            tracing::info!(spec = %site, threads = workers.threads(), "generating synthetic terrain");
            site.generate_on(workers)
        } else {
            load_dem(dem, &self.base_dir)?
        };
        self.terrain.height_frame.to_z_up(&mut dem);
        Ok(downsample(&dem, self.terrain.downsample)?)
    }

    /// The priority on the working grid `g`.
    pub fn load_priority(&self, g: &GridGeometry) -> Result<Grid<f32>, ScenarioError> {
        let Some(p) = &self.priority else { return Ok(priority::uniform(*g, 1.0)?) };
        if let Some(file) = &p.grid {
            if !p.regions.is_empty() {
                return Err(ScenarioError::Parse {
                    origin: "[priority]".into(),
                    message: "give either grid or regions, not both".into(),
                });
            }
            let grid = load_dem(file, &self.base_dir)?;
            let grid = downsample(&grid, self.terrain.downsample)?;
            if !same_grid(grid.geometry(), g) {
                return Err(ScenarioError::PriorityGeometry {
                    file: file.clone(),
                    expected: *g,
                    found: *grid.geometry(),
                });
            }
            return Ok(priority::from_grid(grid, g)?);
        }
        Ok(priority::from_regions(*g, p.default, &p.regions)?)
    }

    /// Builds the engine: terrain, priority, instruments, then every observation in its given
    /// state (added, then scheduled / committed / executed as needed, in file order), its bulk
    /// work on every core ([`Self::build_with`]).
    pub fn build(&self, config: &EngineConfig) -> Result<CoverageEngine, ScenarioError> {
        self.build_with(config, Threads::All)
    }

    /// [`Self::build`] with the terrain generation, the overlays and the engine's later bulk
    /// work on `threads` threads ([`CoverageEngine::with_threads`]): the same engine, bit for
    /// bit, on any count. The observations' events go through
    /// [`CoverageEngine::apply_batch`] in file order.
    pub fn build_with(&self, config: &EngineConfig, threads: Threads) -> Result<CoverageEngine, ScenarioError> {
        let workers = Workers::new(threads);
        let terrain = self.load_terrain_on(&workers)?;
        let g = *terrain.geometry();
        let priority = self.load_priority(&g)?;
        let instruments = self.instruments()?;
        let mut engine = CoverageEngine::new(terrain, priority, instruments, *config)
            .map_err(ScenarioError::Engine)?
            .with_workers(workers);
        // Events in file order, up to the first observation naming an unknown instrument (whose
        // error comes after those of the observations before it).
        let (mut events, mut owners) = (Vec::new(), Vec::new());
        let mut unknown = None;
        for o in &self.observation {
            let id = o.id;
            let Some(instrument) = engine.instrument_id(&o.instrument) else {
                unknown = Some(ScenarioError::UnknownInstrument { id, name: o.instrument.clone() });
                break;
            };
            let spec = ObservationSpec {
                id,
                instrument,
                position: Point2::new(o.x, o.y),
                azimuth_deg: o.azimuth_deg,
                cost: o.cost,
            };
            events.push(Event::Add(spec));
            let steps: &[fn(ObsId) -> Event] = match o.state {
                ObsState::Requested => &[],
                ObsState::Pending => &[Event::Schedule],
                ObsState::Committed => &[Event::Schedule, Event::Commit],
                ObsState::Executed => &[Event::Schedule, Event::Commit, Event::Execute],
            };
            events.extend(steps.iter().map(|f| f(id)));
            owners.resize(events.len(), id);
        }
        engine
            .apply_batch(&events)
            .map_err(|e| ScenarioError::Observation { id: owners[e.index], reason: e.reason })?;
        match unknown {
            Some(e) => Err(e),
            None => Ok(engine),
        }
    }
}

/// Relative tolerance on the cell size and the origin (in cells) when comparing two grids: files
/// of one grid written by different tools round their corners through decimal text.
const SAME_GRID_TOLERANCE: Real = 1e-9;

/// Whether `a` and `b` are the same grid: rows, columns, cell size and top-left corner.
fn same_grid(a: &GridGeometry, b: &GridGeometry) -> bool {
    let cell = b.cell_size;
    let close = |x: Real, y: Real| (x - y).abs() <= SAME_GRID_TOLERANCE * cell.max(x.abs().max(y.abs()));
    a.rows == b.rows
        && a.cols == b.cols
        && (a.cell_size - cell).abs() <= SAME_GRID_TOLERANCE * cell
        && close(a.origin_x, b.origin_x)
        && close(a.origin_y, b.origin_y)
}

/// A geometry for messages: "87 x 61 cells of 10 m, top-left corner (0, 870)".
fn describe(g: &GridGeometry) -> String {
    format!("{} x {} cells of {} m, top-left corner ({}, {})", g.rows, g.cols, g.cell_size, g.origin_x, g.origin_y)
}

fn load_dem(dem: &str, base: &Path) -> Result<Grid<f32>, TerrainError> {
    terrain::open(dem, base)
}

fn downsample(g: &Grid<f32>, k: usize) -> Result<Grid<f32>, TerrainError> {
    terrain::downsample(g, k)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"
[terrain]
dem = "synthetic:craters?seed=3&size=40&cell=0.5"
[priority]
regions = [{ x_min = 0.0, y_min = 0.0, x_max = 5.0, y_max = 5.0, weight = 0.2 }]
default = 1.0
[[instrument]]
name = "navcam"
mast_height = 1.5
fov_deg = 360.0
r0 = 0.6
r1 = 6.0
q1 = 0.5
r2 = 9.0
q_spread = 0.2
[[observation]]
id = 1
instrument = "navcam"
x = 10.0
y = 10.0
[[observation]]
id = 2
instrument = "navcam"
x = 12.0
y = 10.0
state = "executed"
"#;

    #[test]
    fn a_scenario_builds_with_states() {
        let s = Scenario::from_toml_str(SMALL).expect("parses");
        let e = s.build(&EngineConfig::default()).expect("builds");
        assert_eq!(e.state(1), Some(ObsState::Requested));
        assert_eq!(e.state(2), Some(ObsState::Executed));
        assert!(e.executed_score() > 0.0);
        assert_eq!(e.executed_score(), e.pending_score());
        assert_eq!(e.priority().at(39, 0), 0.2);
    }

    #[test]
    fn unknown_keys_are_errors() {
        let bad = SMALL.replace("fov_deg", "fov_degs");
        let err = Scenario::from_toml_str(&bad).expect_err("typo");
        assert!(err.to_string().contains("fov_degs"), "{err}");
        let bad = SMALL.replace("[terrain]", "[terrain]\ndownsampel = 2");
        assert!(Scenario::from_toml_str(&bad).is_err());
    }

    #[test]
    fn json_has_the_same_keys() {
        let s = Scenario::from_toml_str(SMALL).expect("parses");
        let j = serde_json::to_string(&s).expect("serialises");
        let back = Scenario::from_json_str(&j).expect("parses back");
        assert_eq!(back, s);
    }

    #[test]
    fn bad_observations_name_their_id() {
        let bad = SMALL.replace("instrument = \"navcam\"\nx = 12.0", "instrument = \"pancam\"\nx = 12.0");
        let s = Scenario::from_toml_str(&bad).expect("parses");
        assert!(matches!(s.build(&EngineConfig::default()), Err(ScenarioError::UnknownInstrument { id: 2, .. })));
        let bad = SMALL.replace("x = 12.0", "x = 120.0");
        let s = Scenario::from_toml_str(&bad).expect("parses");
        assert!(matches!(s.build(&EngineConfig::default()), Err(ScenarioError::Observation { id: 2, .. })));
    }

    #[test]
    fn a_priority_grid_off_the_dem_grid_is_refused() {
        let dir = std::env::temp_dir().join(format!("covrank-scenario-priority-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let dem = crate::test_data::dir().join("volcano_maungawhau_10m.f32");
        let write = |name: &str, origin_x: f64, origin_y: f64, cell: f64| {
            let geometry = GridGeometry::new(87, 61, cell, origin_x, origin_y).expect("geometry");
            let grid = Grid::filled(geometry, 0.5f32);
            terrain::write_geotiff_f32(&dir.join(name), &grid).expect("write");
        };
        write("same.tif", 0.0, 870.0, 10.0);
        write("east.tif", 5.0, 870.0, 10.0);
        write("north.tif", 0.0, 1870.0, 10.0);
        write("rounded.tif", 1e-12, 870.0 + 1e-10, 10.0);
        let scenario = |grid: &str| {
            let text =
                format!("[terrain]\ndem = {:?}\n[priority]\ngrid = {grid:?}\n", dem.to_str().expect("utf-8 path"));
            let mut s = Scenario::from_toml_str(&text).expect("parses");
            s.base_dir = dir.clone();
            s
        };
        for ok in ["same.tif", "rounded.tif"] {
            let s = scenario(ok);
            let g = *s.load_terrain().expect("volcano").geometry();
            assert!(s.load_priority(&g).expect(ok).data().iter().all(|&w| w == 0.5), "{ok}");
        }
        for (shifted, found) in [("east.tif", "top-left corner (5, 870)"), ("north.tif", "top-left corner (0, 1870)")] {
            let s = scenario(shifted);
            let g = *s.load_terrain().expect("volcano").geometry();
            let err = s.load_priority(&g).expect_err(shifted);
            assert!(matches!(err, ScenarioError::PriorityGeometry { .. }), "{err}");
            let msg = err.to_string();
            assert!(
                msg.contains(&format!("scenario priority grid {shifted}: 87 x 61 cells of 10 m, {found}")),
                "{msg}"
            );
            assert!(msg.contains("is not the DEM's grid, 87 x 61 cells of 10 m, top-left corner (0, 870)"), "{msg}");
            assert!(s.build(&EngineConfig::default()).is_err(), "{shifted}: the engine is not built");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
