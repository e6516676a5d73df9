//! [`Observation`]: a new observation as plain numbers (map x and y rather than a point), the one
//! form of an observation's fields outside the engine: what a host's client sends (one
//! `EVENT_ADD`) and what a durable service records of an observation (its journal's adds and its
//! snapshots' observations, postcard-encoded field by field in this order), with the conversions
//! to and from the engine's [`ObservationSpec`](crate::engine::ObservationSpec).

/// A new observation (state requested).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "service", derive(serde::Serialize, serde::Deserialize))]
pub struct Observation {
    /// observation id (unique among live observations)
    pub id: u32,
    /// instrument index (the client's `Client::instrument` looks it up by name)
    pub instrument: u16,
    /// map x (east), metres
    pub x: f64,
    /// map y (north), metres
    pub y: f64,
    /// centre of the field of view, degrees clockwise from north
    pub azimuth_deg: f64,
    /// cost (> 0); a host may send 0, which the service reads as 1.0
    pub cost: f64,
}

#[cfg(feature = "engine")]
impl From<&crate::engine::ObservationSpec> for Observation {
    fn from(s: &crate::engine::ObservationSpec) -> Self {
        let crate::engine::ObservationSpec { id, instrument, position, azimuth_deg, cost } = *s;
        Self { id, instrument, x: position.x, y: position.y, azimuth_deg, cost }
    }
}

#[cfg(feature = "engine")]
impl From<Observation> for crate::engine::ObservationSpec {
    fn from(o: Observation) -> Self {
        let Observation { id, instrument, x, y, azimuth_deg, cost } = o;
        Self { id, instrument, position: crate::engine::Point2::new(x, y), azimuth_deg, cost }
    }
}
