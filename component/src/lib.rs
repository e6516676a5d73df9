//! covrank-component: the coverage-ranking engine of "Spatial Coverage Planning for a Planetary
//! Rover" (Gaines, Estlin, Chouinard; JPL), the iceoryx2 service that shares it with a host
//! planner, and the Rust client hosts use.
//!
//! * [`engine`]: pure algorithms (terrain, visibility, instruments, overlays, coverage matrices,
//!   rankings, observation lifecycle). Never imports iceoryx2; `#![forbid(unsafe_code)]`.
//! * [`service`]: the iceoryx2 runtime (event loop, validation at the edge, publication).
//! * [`client`]: the Rust host handle.

pub mod engine;

pub mod client;
pub mod service;

#[cfg(test)]
mod test_data;
