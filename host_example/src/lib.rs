//! covrank example host: a CASPER-like continuous planner and a simulated rover that use the
//! coverage-ranking service.
#![forbid(unsafe_code)]

pub mod contract;
pub mod in_process;
pub mod instrument;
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

pub use ranker::{CoverageRanker, RankerError, RankingView};
