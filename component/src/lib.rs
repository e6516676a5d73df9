//! covrank-component: the coverage-ranking engine of "Spatial Coverage Planning for a Planetary
//! Rover" (Gaines, Estlin, Chouinard; JPL), the iceoryx2 service that shares it with a host
//! planner, and the Rust client hosts use.
//!
//! * [`engine`] (feature `engine`): pure algorithms (terrain, visibility, instruments, overlays,
//!   coverage matrices, rankings, observation lifecycle). Never imports iceoryx2;
//!   `#![forbid(unsafe_code)]`.
//! * [`service`] (feature `service`, with `engine`): the iceoryx2 runtime (event loop, validation
//!   at the edge, publication).
//! * [`client`] (feature `client`): the Rust host handle; `#![forbid(unsafe_code)]`.
//! * [`transport`] (with `service` or `client`): the services of an instance with their QoS,
//!   node and port set-up, shared by the service and the client.
//!
//! Every feature is on by default. A host that only talks to a service builds
//! `default-features = false, features = ["client"]`: covrank-ipc-types, iceoryx2, thiserror and
//! tracing, none of the engine's dependencies.

#[cfg(feature = "engine")]
pub mod engine;

#[cfg(feature = "client")]
pub mod client;
#[cfg(any(feature = "client", feature = "service"))]
pub mod observation;
#[cfg(feature = "service")]
pub mod service;
#[cfg(any(feature = "client", feature = "service"))]
pub mod transport;

#[cfg(all(test, feature = "engine"))]
mod test_data;
