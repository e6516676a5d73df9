//! The engine: the algorithms of the paper, pure Rust, no I/O beyond reading input files and
//! never iceoryx2 (the service wraps it).
//!
//! * [`grid`]: row-major grids with map-frame geometry, patches.
//! * [`terrain`]: DEM readers (GeoTIFF, ESRI ASCII, raw `.f32` + `.json`), height frame,
//!   downsampling, the synthetic site generator.
//! * [`visibility`]: line of sight, the R3 definition and the production algorithm.
#![forbid(unsafe_code)]

pub mod grid;
pub mod math;
pub mod terrain;
pub mod visibility;
