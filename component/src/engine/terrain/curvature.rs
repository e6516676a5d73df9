//! The curvature of the body the rover is on, with atmospheric refraction, as viewshed tools
//! apply it: every height lowered by its horizontal distance from the observer.
//!
//! A point at horizontal distance d from the observer lies d^2 / (2R) below the observer's
//! tangent plane on a sphere of radius R; refraction bends sight lines down towards the surface
//! and gives back the fraction k (the refraction coefficient) of that drop. So each height is
//! lowered by
//!
//! ```text
//! drop(d) = d^2 (1 - k) / (2R)
//! ```
//!
//! and the flat-terrain line of sight is run on the lowered heights. This is GRASS
//! `r.viewshed -c -r` (refraction coefficient k, default 0.14286) and GDAL `gdal_viewshed -cc`,
//! whose curvature coefficient is the factor 1 - k applied as "height - cc * d^2 / diameter"
//! (default 0.85714 for visible light on Earth, that is k = 0.14286; 1 is curvature without
//! refraction, 0 flat terrain); GDAL takes R from the semi-major axis of the DEM's ellipsoid.
//!
//! Per body ([`Body`]): Earth, R = 6 378 137 m (the WGS 84 semi-major axis GDAL uses) and
//! k = 0.14286 (GDAL's and GRASS's default); Mars, R = 3 389 500 m (IAU mean radius) and k = 0,
//! since its atmosphere, about 0.6 % of Earth's surface pressure, bends light about a hundred
//! times less than Earth's; the Moon, R = 1 737 400 m and k = 0 (no atmosphere).

use super::TerrainError;
use crate::engine::grid::Grid;
use crate::engine::math::{Point2, Real};

/// A body a rover may be on, with its radius and default refraction coefficient.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Body {
    /// R = 6 378 137 m (WGS 84 semi-major axis), k = 0.14286
    Earth,
    /// R = 3 389 500 m (IAU mean radius), k = 0
    Mars,
    /// R = 1 737 400 m (IAU mean radius), k = 0
    Moon,
}

impl Body {
    /// Radius, metres.
    pub fn radius(self) -> Real {
        match self {
            Body::Earth => 6_378_137.0,
            Body::Mars => 3_389_500.0,
            Body::Moon => 1_737_400.0,
        }
    }

    /// Default refraction coefficient k (the share of the curvature drop refraction gives back).
    pub fn refraction(self) -> Real {
        match self {
            Body::Earth => EARTH_REFRACTION,
            Body::Mars | Body::Moon => 0.0,
        }
    }
}

/// Earth's refraction coefficient for visible light: GRASS's default, and 1 minus GDAL's default
/// curvature coefficient 0.85714.
pub const EARTH_REFRACTION: Real = 0.14286;

/// Curvature of a sphere of `radius` metres with refraction coefficient `refraction`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Curvature {
    radius: Real,
    refraction: Real,
}

impl Curvature {
    /// A sphere of `radius` metres (finite, > 0) with refraction coefficient `refraction`
    /// (finite, in -1 ..= 1: 0 none, 1 a sight line that follows the surface).
    pub fn new(radius: Real, refraction: Real) -> Result<Self, TerrainError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(TerrainError::Parameter(format!(
                "the body radius {radius} must be a finite number of metres > 0"
            )));
        }
        if !(refraction.is_finite() && (-1.0..=1.0).contains(&refraction)) {
            return Err(TerrainError::Parameter(format!(
                "the refraction coefficient {refraction} must be a number in -1 ..= 1 (Earth: {EARTH_REFRACTION})"
            )));
        }
        Ok(Self { radius, refraction })
    }

    /// The body's radius and default refraction.
    pub fn of(body: Body) -> Self {
        Self { radius: body.radius(), refraction: body.refraction() }
    }

    /// Radius, metres.
    pub fn radius(&self) -> Real {
        self.radius
    }

    /// Refraction coefficient k.
    pub fn refraction(&self) -> Real {
        self.refraction
    }

    /// How far a point at horizontal distance `d` metres is lowered: d^2 (1 - k) / (2R).
    pub fn drop(&self, d: Real) -> Real {
        d * d * (1.0 - self.refraction) / (2.0 * self.radius)
    }

    /// `terrain` with every cell lowered by [`Curvature::drop`] of its centre's horizontal
    /// distance from `observer` (map frame); unknown cells stay unknown.
    pub fn lowered(&self, terrain: &Grid<f32>, observer: &Point2) -> Grid<f32> {
        let g = *terrain.geometry();
        let mut out = terrain.clone();
        for r in 0..g.rows {
            for c in 0..g.cols {
                let p = g.cell_center(r, c);
                let d = (p.x - observer.x).hypot(p.y - observer.y);
                let i = g.index(r, c);
                let z = out.data()[i];
                out.data_mut()[i] = (Real::from(z) - self.drop(d)) as f32;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::grid::GridGeometry;

    #[test]
    fn the_drop_is_the_geometric_one_less_refraction() {
        // 10 km on Earth without refraction: 100e6 / 12.756e6 = 7.84 m
        let c = Curvature::new(Body::Earth.radius(), 0.0).expect("valid");
        assert!((c.drop(10_000.0) - 1e8 / (2.0 * 6_378_137.0)).abs() < 1e-12);
        // GDAL's default: the drop times its coefficient 0.85714
        let earth = Curvature::of(Body::Earth);
        assert!((earth.drop(10_000.0) - 0.85714 * 1e8 / (2.0 * 6_378_137.0)).abs() < 1e-9);
        assert_eq!(Curvature::of(Body::Mars).drop(1000.0), 1e6 / (2.0 * 3_389_500.0));
        assert_eq!(Curvature::of(Body::Moon).refraction(), 0.0);
        assert_eq!(c.drop(0.0), 0.0);
    }

    #[test]
    fn bad_radii_and_coefficients_are_refused() {
        for (r, k) in [(0.0, 0.0), (-1.0, 0.0), (f64::NAN, 0.0), (f64::INFINITY, 0.0), (1.0, 1.5), (1.0, f64::NAN)] {
            assert!(Curvature::new(r, k).is_err(), "radius {r}, k {k}");
        }
        assert!(Curvature::new(1.0, 1.0).is_ok());
    }

    #[test]
    fn lowering_follows_the_distance_from_the_observer_and_keeps_nodata() {
        let g = GridGeometry::new(3, 4, 100.0, 0.0, 300.0).expect("geometry");
        let mut t = Grid::filled(g, 10.0f32);
        t.set(2, 3, f32::NAN);
        let c = Curvature::new(1000.0, 0.5).expect("valid");
        let obs = g.cell_center(0, 0);
        let low = c.lowered(&t, &obs);
        assert_eq!(low.at(0, 0), 10.0);
        // (0, 1): 100 m away, 100^2 * 0.5 / 2000 = 2.5 m lower
        assert_eq!(low.at(0, 1), 7.5);
        let d = 200f64.hypot(100.0);
        assert_eq!(low.at(1, 2), (10.0 - d * d * 0.5 / 2000.0) as f32);
        assert!(low.at(2, 3).is_nan());
        assert_eq!(low.geometry(), t.geometry());
    }
}
