//! covrank example host: a CASPER-like continuous planner and a simulated rover that use the
//! coverage-ranking service (paper sections III and IV).
//!
//! Read this crate as the documentation of the client: everything the planner asks the service
//! goes through one small trait, [`CoverageRanker`], and the calls below are all a planner needs.
//!
//! # The call sequence
//!
//! 1. **Connect** to a ranker: [`ipc::IpcRanker::connect`] to a running `covrank serve` (iceoryx2
//!    shared memory; each event is one `Client::call`: send, wait for the answer, then for the
//!    ranking after it), or [`in_process::InProcessRanker`] around a
//!    [`CoverageEngine`](covrank_component::engine::CoverageEngine) in this process. The ranker knows the working
//!    grid ([`CoverageRanker::geometry`]): terrain patches are given in its rows and columns.
//! 2. **Add** every candidate observation: `Event::Add(ObservationSpec)` (state requested).
//! 3. **Plan** (the loop of Fig. 2, [`planner::Planner::plan_cycle`]): read
//!    [`CoverageRanker::view`]; to improve the plan take the requested observation ranked highest
//!    (`view().requested[0]`, or the service's probabilistic `view().suggested_add`) and send
//!    `Event::Schedule(id)`; to repair a conflict shed the pending observation ranked lowest
//!    (`view().pending[0]` or `view().suggested_shed`) with `Event::Unschedule(id)`. Each answer
//!    comes with a fresh ranking, so the next pick already accounts for the overlap.
//! 4. **Commit** an observation as it nears execution: `Event::Commit(id)`; if a problem appears
//!    before it runs, `Event::Rescind(id)` returns it to requested (Fig. 3).
//! 5. **Execute**: `Event::Execute(id)` when the rover took it, then send what it saw as
//!    `Event::TerrainPatch(GridPatch)` so later rankings use the better terrain.
//! 6. **Read coverage** whenever useful: [`CoverageRanker::executed_matrix`] (E) and
//!    [`CoverageRanker::pending_matrix`] (P); `view().upper_bound` bounds what more observations
//!    could add.
//!
//! ```
//! use covrank_component::engine::{CoverageEngine, EngineConfig, Event, Grid, GridGeometry,
//!     ObsState, ObservationSpec, Point2};
//! use covrank_host_example::{CoverageRanker, in_process::InProcessRanker, instrument::InstrumentModel};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // a flat 20 m x 20 m site, uniform priority, one panorama instrument (index 0)
//! let g = GridGeometry::new(40, 40, 0.5, 0.0, 20.0)?;
//! let engine = CoverageEngine::new(Grid::filled(g, 0.0), Grid::filled(g, 1.0),
//!     vec![InstrumentModel::navcam_panorama().to_engine()?], EngineConfig::default())?;
//! let mut ranker = InProcessRanker::new(engine, 16, 4);
//!
//! // 2. add candidates
//! for (id, x) in [(1, 5.0), (2, 6.0), (3, 15.0)] {
//!     let spec = ObservationSpec { id, instrument: 0, position: Point2::new(x, 10.0), azimuth_deg: 0.0, cost: 1.0 };
//!     ranker.send(&Event::Add(spec))?;
//! }
//! // 3. improve: schedule the best; the ranking after it accounts for the overlap
//! let best = ranker.view().requested[0].id;
//! ranker.send(&Event::Schedule(best))?;
//! let next = ranker.view().requested[0].id;
//! assert_eq!(next, 3, "the far observation now adds more than the one next to the first");
//! ranker.send(&Event::Schedule(next))?;
//! // 4. and 5. commit near execution, execute, report the terrain seen
//! ranker.send(&Event::Commit(best))?;
//! ranker.send(&Event::Execute(best))?;
//! assert_eq!(ranker.state(best), Some(ObsState::Executed));
//! assert!(ranker.view().executed_score > 0.0);
//! // 6. coverage matrices
//! let e = ranker.executed_matrix()?;
//! assert_eq!(e.geometry(), &g);
//! # Ok(())
//! # }
//! ```
//!
//! # The pieces
//!
//! * [`ranker`]: the [`CoverageRanker`] trait and the [`RankingView`] it keeps.
//! * [`ipc`]: the trait over the service client; [`in_process`]: over the engine in this process.
//! * [`planner`]: the continuous planner (improve, repair, lifecycle) and the baselines.
//! * [`plan`]: plan steps, timelines (position, energy, data, time) and conflicts.
//! * [`tsp`]: nearest neighbour + 2-opt ordering of the traverses.
//! * [`mission`]: resources (battery, solar day curve, data, drive) and observation needs.
//! * [`rover`]: the simulated rover and its surprises; [`run`]: one mission end to end.
//! * [`site`]: the built-in site (true terrain, a priori map, priorities, candidates), scenarios.
//! * [`raster`], [`figure`], [`pictures`]: pixels and PNG output, charts with axes, scale bars,
//!   north arrows and legends in the bundled font, and the demo's figures;
//!   [`viewshed_picture`]: the picture of a viewshed over hillshaded terrain.
#![forbid(unsafe_code)]

pub mod contract;
pub mod figure;
pub mod in_process;
pub mod instrument;
pub mod ipc;
pub mod mission;
pub mod pictures;
pub mod plan;
pub mod planner;
pub mod ranker;
pub mod raster;
pub mod rover;
pub mod run;
pub mod site;
pub mod tsp;
pub mod viewshed_picture;

pub use ranker::{CoverageRanker, RankerError, RankingView};
