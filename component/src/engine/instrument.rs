//! Instruments: mast and target height, field of view, and the coverage-quality profile.
//!
//! The quality profile of the paper (section IV-B, Fig. 7b) is a function of the horizontal
//! distance d between the observer and a cell centre: 0 for d <= r0 (the rover body), falling
//! linearly from 1 at r0 to q1 at r1 (the primary range), then from q_spread at r1 linearly to 0
//! at r2 (the "spreading out" band). [`QualityProfile`] stores it as a generic knot list so other
//! shapes can be given too.
//!
//! Boundaries, so that every cell has one answer:
//! * **Quality.** Segments are closed on the far side: quality is 0 at d = r0 exactly (the rover
//!   body), q1 at d = r1 exactly (the primary range's end value wins at the jump), and 0 beyond
//!   r2. Distance is horizontal, observer point to cell centre.
//! * **Field of view.** Inclusive: a bearing exactly width/2 from the azimuth is inside; a
//!   360-degree field of view skips the bearing test. Elevation limits compare the angle from the
//!   eye to the target point (cell elevation + target height) with the horizontal.
//!
//! Shipped defaults are MER/MSL-like; each names its source in a comment. Their ranges are
//! coverage-planning choices (how far a product is still useful for mapping), not optical limits.

use serde::{Deserialize, Serialize};

use super::grid::{CellWindow, Grid};
use super::math::{Point2, Real, bearing_deg, bearing_difference_deg};
use super::visibility::{SightOrigin, ViewshedRequest, VisibilityError};

/// Errors of instrument construction; each names the field at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InstrumentError {
    /// The name is empty.
    #[error("instrument name must not be empty")]
    EmptyName,
    /// A numeric field is NaN or infinite.
    #[error("instrument {name:?}: {field} = {value} is not a finite number")]
    NonFinite {
        /// instrument name
        name: String,
        /// the field
        field: &'static str,
        /// its value
        value: Real,
    },
    /// A numeric field is outside its allowed range.
    #[error("instrument {name:?}: {field} = {value} is out of range ({allowed})")]
    OutOfRange {
        /// instrument name
        name: String,
        /// the field
        field: &'static str,
        /// its value
        value: Real,
        /// the allowed range, in words
        allowed: &'static str,
    },
    /// The quality profile's knots are not usable.
    #[error("instrument {name:?}: quality profile: {reason}")]
    BadProfile {
        /// instrument name
        name: String,
        /// what is wrong
        reason: String,
    },
}

/// A point of a piecewise-linear quality profile: quality `quality` at distance `distance` metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Knot {
    /// horizontal distance from the observer, metres
    pub distance: Real,
    /// coverage quality in [0, 1]
    pub quality: Real,
}

/// Coverage quality as a function of horizontal distance: piecewise linear through knots sorted
/// by distance (two knots at the same distance make a jump).
///
/// Evaluation: quality is 0 for d <= the first knot's distance and for d > the last knot's; on
/// each segment (d_i, d_{i+1}] it is linear from q_i to q_{i+1} (segments are closed on the far
/// side, so at a jump the value of the nearer segment holds: at d = r1 the quality is q1).
#[derive(Debug, Clone, PartialEq)]
pub struct QualityProfile {
    knots: Vec<Knot>,
}

impl QualityProfile {
    /// The paper's profile: 0 up to r0, 1 at r0 falling to q1 at r1, q_spread at r1 falling to 0
    /// at r2. Requires 0 <= r0 <= r1 <= r2 (finite) and q1, q_spread in [0, 1].
    pub fn paper(r0: Real, r1: Real, q1: Real, r2: Real, q_spread: Real) -> Result<Self, String> {
        let knots = vec![
            Knot { distance: r0, quality: 1.0 },
            Knot { distance: r1, quality: q1 },
            Knot { distance: r1, quality: q_spread },
            Knot { distance: r2, quality: 0.0 },
        ];
        Self::from_knots(knots)
    }

    /// A generic profile. Knots must be at least two, with finite distances >= 0 in
    /// non-decreasing order and qualities in [0, 1].
    pub fn from_knots(knots: Vec<Knot>) -> Result<Self, String> {
        if knots.len() < 2 {
            return Err(format!("needs at least 2 knots, got {}", knots.len()));
        }
        for (i, k) in knots.iter().enumerate() {
            if !(k.distance.is_finite() && k.distance >= 0.0) {
                return Err(format!("knot {i}: distance {} must be finite and >= 0", k.distance));
            }
            if !(k.quality.is_finite() && (0.0..=1.0).contains(&k.quality)) {
                return Err(format!("knot {i}: quality {} must lie in [0, 1]", k.quality));
            }
            if i > 0 && k.distance < knots[i - 1].distance {
                return Err(format!(
                    "knot {i}: distance {} is smaller than the previous knot's {}",
                    k.distance,
                    knots[i - 1].distance
                ));
            }
        }
        Ok(Self { knots })
    }

    /// The knots.
    pub fn knots(&self) -> &[Knot] {
        &self.knots
    }

    /// The smallest distance with non-zero quality is above this (r0).
    pub fn min_range(&self) -> Real {
        self.knots[0].distance
    }

    /// Quality is 0 beyond this distance (r2).
    pub fn max_range(&self) -> Real {
        self.knots[self.knots.len() - 1].distance
    }

    /// Quality at horizontal distance `d` metres (see the type's documentation).
    pub fn quality(&self, d: Real) -> Real {
        let k = &self.knots;
        if d.is_nan() || d <= k[0].distance || d > k[k.len() - 1].distance {
            return 0.0;
        }
        for w in k.windows(2) {
            let (a, b) = (w[0], w[1]);
            if d > a.distance && d <= b.distance {
                let span = b.distance - a.distance;
                // span > 0 here: d lies strictly above a.distance and at most b.distance.
                let t = (d - a.distance) / span;
                return a.quality + t * (b.quality - a.quality);
            }
        }
        0.0
    }
}

/// Where an instrument may look, besides range: azimuth width around the observation's
/// azimuth, and optional elevation limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldOfView {
    /// full azimuth width, degrees in (0, 360]; 360 is a panorama
    pub width_deg: Real,
    /// lowest elevation angle seen, degrees (negative looks down); `None` = no limit
    pub min_elevation_deg: Option<Real>,
    /// highest elevation angle seen, degrees; `None` = no limit
    pub max_elevation_deg: Option<Real>,
}

impl FieldOfView {
    /// Is a target at map point `target` (elevation angle `elevation_deg` from the eye) inside
    /// the field of view of an observer at `observer` looking at `azimuth_deg`?
    ///
    /// A cell is in the field of view when the bearing from the observer to its centre is within
    /// width/2 of the azimuth (inclusive); a 360-degree field of view contains everything.
    pub fn contains(&self, observer: &Point2, target: &Point2, azimuth_deg: Real, elevation_deg: Real) -> bool {
        if self.width_deg < 360.0 {
            let b = bearing_deg(observer, target);
            if bearing_difference_deg(b, azimuth_deg) > self.width_deg / 2.0 {
                return false;
            }
        }
        if let Some(lo) = self.min_elevation_deg
            && elevation_deg < lo
        {
            return false;
        }
        if let Some(hi) = self.max_elevation_deg
            && elevation_deg > hi
        {
            return false;
        }
        true
    }

    /// Are elevation limits set (so the elevation angle must be computed)?
    pub fn has_elevation_limits(&self) -> bool {
        self.min_elevation_deg.is_some() || self.max_elevation_deg.is_some()
    }
}

/// An instrument as the engine uses it (validated).
#[derive(Debug, Clone, PartialEq)]
pub struct Instrument {
    /// unique name ("navcam")
    pub name: String,
    /// eye height above the terrain under the observation point, metres (>= 0)
    pub mast_height: Real,
    /// height above each target cell's terrain that must be seen, metres (>= 0)
    pub target_height: Real,
    /// the field of view
    pub fov: FieldOfView,
    /// quality against horizontal distance
    pub profile: QualityProfile,
}

/// The scenario's `[[instrument]]` table (`docs/scenario.md`). Either the paper's five numbers
/// (`r0, r1, q1, r2, q_spread`) or a generic `knots` list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstrumentSpec {
    /// unique name
    pub name: String,
    /// eye height, metres (default 1.5)
    #[serde(default = "default_mast")]
    pub mast_height: Real,
    /// target height, metres (default 0)
    #[serde(default)]
    pub target_height: Real,
    /// azimuth width, degrees in (0, 360] (default 360)
    #[serde(default = "default_fov")]
    pub fov_deg: Real,
    /// optional lowest elevation angle, degrees
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_elevation_deg: Option<Real>,
    /// optional highest elevation angle, degrees
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_elevation_deg: Option<Real>,
    /// rover body radius: quality 0 for d <= r0
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r0: Option<Real>,
    /// end of the primary range
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r1: Option<Real>,
    /// quality at r1 (end of the primary range)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q1: Option<Real>,
    /// end of the spreading band (quality 0 beyond)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r2: Option<Real>,
    /// quality at the start of the spreading band
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_spread: Option<Real>,
    /// a generic profile instead of r0..q_spread
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub knots: Option<Vec<Knot>>,
}

fn default_mast() -> Real {
    1.5
}
fn default_fov() -> Real {
    360.0
}

impl InstrumentSpec {
    /// Validates the table into an [`Instrument`].
    pub fn build(&self) -> Result<Instrument, InstrumentError> {
        let name = self.name.clone();
        if name.trim().is_empty() {
            return Err(InstrumentError::EmptyName);
        }
        let finite = |field: &'static str, value: Real| -> Result<Real, InstrumentError> {
            if value.is_finite() {
                Ok(value)
            } else {
                Err(InstrumentError::NonFinite { name: name.clone(), field, value })
            }
        };
        let range = |field: &'static str, value: Real, ok: bool, allowed: &'static str| {
            if ok { Ok(()) } else { Err(InstrumentError::OutOfRange { name: name.clone(), field, value, allowed }) }
        };
        let mast = finite("mast_height", self.mast_height)?;
        range("mast_height", mast, mast >= 0.0, ">= 0")?;
        let target = finite("target_height", self.target_height)?;
        range("target_height", target, target >= 0.0, ">= 0")?;
        let fov = finite("fov_deg", self.fov_deg)?;
        range("fov_deg", fov, fov > 0.0 && fov <= 360.0, "(0, 360]")?;
        let lo = self.min_elevation_deg.map(|v| finite("min_elevation_deg", v)).transpose()?;
        let hi = self.max_elevation_deg.map(|v| finite("max_elevation_deg", v)).transpose()?;
        for (field, v) in [("min_elevation_deg", lo), ("max_elevation_deg", hi)] {
            if let Some(v) = v {
                range(field, v, (-90.0..=90.0).contains(&v), "[-90, 90]")?;
            }
        }
        if let (Some(l), Some(h)) = (lo, hi) {
            range("max_elevation_deg", h, h >= l, ">= min_elevation_deg")?;
        }
        let paper = [self.r0, self.r1, self.q1, self.r2, self.q_spread];
        let profile = match (&self.knots, paper.iter().any(Option::is_some)) {
            (Some(_), true) => {
                return Err(InstrumentError::BadProfile {
                    name,
                    reason: "give either knots or r0/r1/q1/r2/q_spread, not both".into(),
                });
            }
            (Some(k), false) => QualityProfile::from_knots(k.clone())
                .map_err(|reason| InstrumentError::BadProfile { name: name.clone(), reason })?,
            (None, _) => {
                let names = ["r0", "r1", "q1", "r2", "q_spread"];
                let mut v = [0.0; 5];
                for i in 0..5 {
                    let Some(x) = paper[i] else {
                        return Err(InstrumentError::BadProfile {
                            name,
                            reason: format!("{} is missing (give r0, r1, q1, r2, q_spread or knots)", names[i]),
                        });
                    };
                    v[i] = finite(names[i], x)?;
                }
                let [r0, r1, q1, r2, qs] = v;
                range("r0", r0, r0 >= 0.0, ">= 0")?;
                range("r1", r1, r1 >= r0, ">= r0")?;
                range("r2", r2, r2 >= r1, ">= r1")?;
                range("q1", q1, (0.0..=1.0).contains(&q1), "[0, 1]")?;
                range("q_spread", qs, (0.0..=1.0).contains(&qs), "[0, 1]")?;
                QualityProfile::paper(r0, r1, q1, r2, qs)
                    .map_err(|reason| InstrumentError::BadProfile { name: name.clone(), reason })?
            }
        };
        Ok(Instrument {
            name: name.clone(),
            mast_height: mast,
            target_height: target,
            fov: FieldOfView { width_deg: fov, min_elevation_deg: lo, max_elevation_deg: hi },
            profile,
        })
    }
}

impl InstrumentSpec {
    /// A spec with the paper's profile `[r0, r1, q1, r2, q_spread]`, target height 0 and no
    /// elevation limits (set the public fields afterwards for anything else). Not validated:
    /// call [`InstrumentSpec::build`].
    pub fn with_paper_profile(name: &str, mast_height: Real, fov_deg: Real, profile: [Real; 5]) -> Self {
        let [r0, r1, q1, r2, q_spread] = profile;
        InstrumentSpec {
            name: name.into(),
            mast_height,
            target_height: 0.0,
            fov_deg,
            min_elevation_deg: None,
            max_elevation_deg: None,
            r0: Some(r0),
            r1: Some(r1),
            q1: Some(q1),
            r2: Some(r2),
            q_spread: Some(q_spread),
            knots: None,
        }
    }
}

impl Instrument {
    fn preset(name: &str, mast: Real, fov: Real, r: [Real; 5]) -> Self {
        let spec = InstrumentSpec::with_paper_profile(name, mast, fov, r);
        // The presets are constants checked by the unit tests below.
        match spec.build() {
            Ok(i) => i,
            Err(e) => unreachable!("preset {name} is valid: {e}"),
        }
    }

    /// Navcam-like panorama (MER/MSL Navcam: 45 deg field of view per frame, stereo pair on the
    /// mast about 1.5-1.9 m above ground; Maki et al. 2003, JGR 108(E12) 8071). The default is a
    /// 360-degree panorama (a mosaic of frames, the common case in the demo); use
    /// [`Instrument::navcam_frame`] for one 45-degree frame. r0 = 0.6 m (rover body,
    /// MER deck ~1.2 m wide), primary range 6 m, spreading band to 9 m.
    pub fn navcam() -> Self {
        Self::preset("navcam", 1.5, 360.0, [0.6, 6.0, 0.5, 9.0, 0.2])
    }

    /// One Navcam frame: 45 deg (Maki et al. 2003), same mast and ranges as [`Instrument::navcam`].
    pub fn navcam_frame() -> Self {
        Self::preset("navcam_frame", 1.5, 45.0, [0.6, 6.0, 0.5, 9.0, 0.2])
    }

    /// Pancam-like: 16 deg field of view, high resolution, on the MER mast ~1.5 m (Bell et al.
    /// 2003, JGR 108(E12) 8063). Narrow but long-ranged: primary range 15 m, spreading to 25 m.
    pub fn pancam() -> Self {
        Self::preset("pancam", 1.5, 16.0, [1.0, 15.0, 0.5, 25.0, 0.2])
    }

    /// Hazcam-like: 124 deg field of view, body-mounted ~0.5 m above ground, looking at the
    /// near field (Maki et al. 2003). Primary range 3 m, spreading to 4 m.
    pub fn hazcam() -> Self {
        Self::preset("hazcam", 0.5, 124.0, [0.3, 3.0, 0.4, 4.0, 0.1])
    }

    /// Mini-TES-like thermal spectrometer: pointed through the Pancam mast assembly (~1.5 m),
    /// 20 mrad (1.1 deg) pixel; a raster of ~10 deg is a typical mapping footprint
    /// (Christensen et al. 2003, JGR 108(E12) 8064). Primary range 10 m, spreading to 15 m.
    pub fn mini_tes() -> Self {
        Self::preset("mini_tes", 1.5, 10.0, [1.0, 10.0, 0.5, 15.0, 0.2])
    }

    /// Contact instrument (Microscopic Imager / APXS on the instrument arm; Herkenhoff et al.
    /// 2003, JGR 108(E12) 8065): reaches ~0.8 m in front of the rover, looks down from ~0.3 m.
    /// Modelled as a 90-degree wedge covering 0.3-0.8 m with full quality.
    pub fn microscopic_imager() -> Self {
        Self::preset("microscopic_imager", 0.3, 90.0, [0.3, 0.8, 1.0, 0.8, 0.0])
    }

    /// The shipped defaults, in a fixed order (used when a scenario lists no instrument).
    pub fn defaults() -> Vec<Self> {
        vec![
            Self::navcam(),
            Self::navcam_frame(),
            Self::pancam(),
            Self::hazcam(),
            Self::mini_tes(),
            Self::microscopic_imager(),
        ]
    }

    /// The range beyond which nothing is covered (r2), metres.
    pub fn max_range(&self) -> Real {
        self.profile.max_range()
    }

    /// The viewshed this instrument asks for from `position` over `window`: its eye at the mast
    /// height over the ground there, its target height, its range (r2) in cells of `terrain`.
    /// Refused when the observer cannot stand there ([`SightOrigin::standing_at`]).
    pub fn viewshed_request(
        &self,
        terrain: &Grid<f32>,
        position: &Point2,
        window: CellWindow,
    ) -> Result<ViewshedRequest, VisibilityError> {
        Ok(ViewshedRequest {
            origin: SightOrigin::standing_at(terrain, position, self.mast_height)?,
            target_height: self.target_height,
            max_distance_cells: self.max_range() / terrain.geometry().cell_size,
            window,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> InstrumentSpec {
        InstrumentSpec {
            name: "t".into(),
            mast_height: 1.5,
            target_height: 0.0,
            fov_deg: 360.0,
            min_elevation_deg: None,
            max_elevation_deg: None,
            r0: Some(0.6),
            r1: Some(6.0),
            q1: Some(0.5),
            r2: Some(9.0),
            q_spread: Some(0.2),
            knots: None,
        }
    }

    #[test]
    fn paper_profile_has_the_documented_shape() {
        let i = spec().build().expect("valid");
        let q = |d| i.profile.quality(d);
        assert_eq!(q(0.0), 0.0);
        assert_eq!(q(0.6), 0.0, "d <= r0 is the rover body");
        assert!((q(0.6 + 1e-9) - 1.0).abs() < 1e-6);
        assert!((q(3.3) - 0.75).abs() < 1e-12, "halfway down the primary range");
        assert!((q(6.0) - 0.5).abs() < 1e-12, "at r1 the primary range's end value holds");
        assert!((q(6.0 + 1e-9) - 0.2).abs() < 1e-6, "then the spreading band starts at q_spread");
        assert!((q(7.5) - 0.1).abs() < 1e-12);
        assert_eq!(q(9.0), 0.0);
        assert_eq!(q(9.1), 0.0);
        assert_eq!(q(f64::NAN), 0.0);
    }

    #[test]
    fn every_shipped_default_is_valid() {
        let d = Instrument::defaults();
        assert_eq!(d.len(), 6);
        assert_eq!(Instrument::navcam_frame().fov.width_deg, 45.0);
        assert_eq!(Instrument::pancam().fov.width_deg, 16.0);
        assert_eq!(Instrument::hazcam().fov.width_deg, 124.0);
        assert!(Instrument::microscopic_imager().max_range() <= 0.8);
        for name in ["navcam", "pancam", "mini_tes"] {
            let i = d.iter().find(|i| i.name == name).expect("shipped");
            assert!((1.5..=2.0).contains(&i.mast_height), "{name} sits on the mast");
        }
        let mut names: Vec<_> = d.iter().map(|i| i.name.as_str()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), d.len(), "names are unique");
    }

    #[test]
    fn bad_specs_name_their_field() {
        let mut s = spec();
        s.r1 = Some(0.1);
        assert!(matches!(s.build(), Err(InstrumentError::OutOfRange { field: "r1", .. })));
        let mut s = spec();
        s.q1 = Some(1.5);
        assert!(matches!(s.build(), Err(InstrumentError::OutOfRange { field: "q1", .. })));
        let mut s = spec();
        s.fov_deg = 0.0;
        assert!(matches!(s.build(), Err(InstrumentError::OutOfRange { field: "fov_deg", .. })));
        let mut s = spec();
        s.fov_deg = 361.0;
        assert!(matches!(s.build(), Err(InstrumentError::OutOfRange { field: "fov_deg", .. })));
        let mut s = spec();
        s.mast_height = f64::NAN;
        assert!(matches!(s.build(), Err(InstrumentError::NonFinite { field: "mast_height", .. })));
        let mut s = spec();
        s.r2 = None;
        assert!(matches!(s.build(), Err(InstrumentError::BadProfile { .. })));
        let mut s = spec();
        s.knots = Some(vec![Knot { distance: 0.0, quality: 1.0 }, Knot { distance: 1.0, quality: 0.0 }]);
        assert!(matches!(s.build(), Err(InstrumentError::BadProfile { .. })), "knots and r0.. together");
        let mut s = spec();
        s.name = " ".into();
        assert_eq!(s.build(), Err(InstrumentError::EmptyName));
    }

    #[test]
    fn generic_knots_interpolate() {
        let p = QualityProfile::from_knots(vec![
            Knot { distance: 1.0, quality: 0.2 },
            Knot { distance: 3.0, quality: 1.0 },
            Knot { distance: 5.0, quality: 0.0 },
        ])
        .expect("valid");
        assert_eq!(p.quality(1.0), 0.0);
        assert!((p.quality(2.0) - 0.6).abs() < 1e-12);
        assert!((p.quality(4.0) - 0.5).abs() < 1e-12);
        assert!(
            QualityProfile::from_knots(vec![
                Knot { distance: 2.0, quality: 0.5 },
                Knot { distance: 1.0, quality: 0.5 }
            ])
            .is_err()
        );
        assert!(QualityProfile::from_knots(vec![Knot { distance: 1.0, quality: 0.5 }]).is_err());
    }

    #[test]
    fn field_of_view_is_centred_on_the_azimuth() {
        let f = FieldOfView { width_deg: 90.0, min_elevation_deg: Some(-30.0), max_elevation_deg: Some(10.0) };
        let o = Point2::new(0.0, 0.0);
        assert!(f.contains(&o, &Point2::new(1.0, 1.0), 90.0, 0.0), "bearing 45 is on the edge of 90 +- 45");
        assert!(!f.contains(&o, &Point2::new(-1.0, 1.0), 90.0, 0.0));
        assert!(f.contains(&o, &Point2::new(0.1, 1.0), 350.0, 0.0), "wraps through north");
        assert!(!f.contains(&o, &Point2::new(1.0, 0.0), 90.0, -40.0), "below the lowest elevation");
        assert!(!f.contains(&o, &Point2::new(1.0, 0.0), 90.0, 20.0), "above the highest elevation");
    }
}
