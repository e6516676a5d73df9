//! The numeric vocabulary of the engine (one place, as parry's `math` module).
//!
//! Map frame: x east, y north, z up, metres. Grid frame: continuous (row, col) where the centre
//! of cell (r, c) is at exactly (r, c); row grows southwards, col eastwards.

/// The scalar type of geometry.
pub type Real = f64;
/// A point in the map frame's horizontal plane (x east, y north), metres.
pub type Point2 = nalgebra::Point2<Real>;
/// A point in the map frame (x east, y north, z up), metres.
pub type Point3 = nalgebra::Point3<Real>;
/// A vector in the map frame's horizontal plane.
pub type Vector2 = nalgebra::Vector2<Real>;
/// A vector in the map frame.
pub type Vector3 = nalgebra::Vector3<Real>;
/// A rigid transform in the map frame (instrument mounting).
pub type Isometry3 = nalgebra::Isometry3<Real>;

/// Bearing of `to` seen from `from`, in degrees clockwise from north, in [0, 360).
pub fn bearing_deg(from: &Point2, to: &Point2) -> Real {
    let d = to - from;
    // atan2(east, north) is clockwise from north.
    let b = d.x.atan2(d.y).to_degrees();
    if b < 0.0 { b + 360.0 } else { b }
}

/// The angle `deg` (finite, of any size) modulo 360, in [0, 360] (exact: the remainder of a
/// division rounds nothing; only a tiny negative angle can round up to 360, the same bearing as
/// 0). An angle already in [0, 360) is returned unchanged, bit for bit.
pub fn modulo_360(deg: Real) -> Real {
    deg.rem_euclid(360.0)
}

/// Smallest absolute difference of two bearings (finite, of any size: each is taken modulo 360
/// first), degrees in [0, 180].
pub fn bearing_difference_deg(a: Real, b: Real) -> Real {
    let d = (modulo_360(a) - modulo_360(b)).rem_euclid(360.0);
    if d > 180.0 { 360.0 - d } else { d }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_of_any_size_are_taken_modulo_360() {
        // 1e17 = 277 777 777 777 777 turns and 280 degrees
        assert_eq!(modulo_360(1e17), 280.0);
        assert_eq!(bearing_difference_deg(275.0, 1e17), 5.0);
        assert_eq!(bearing_difference_deg(-1e17, 80.0), 0.0);
        for x in [0.0, 0.25, 90.0, 179.5, 359.75] {
            assert_eq!(modulo_360(x).to_bits(), Real::to_bits(x), "{x} unchanged");
        }
    }

    #[test]
    fn bearings_are_clockwise_from_north() {
        let o = Point2::new(0.0, 0.0);
        assert!((bearing_deg(&o, &Point2::new(0.0, 1.0)) - 0.0).abs() < 1e-12);
        assert!((bearing_deg(&o, &Point2::new(1.0, 0.0)) - 90.0).abs() < 1e-12);
        assert!((bearing_deg(&o, &Point2::new(0.0, -1.0)) - 180.0).abs() < 1e-12);
        assert!((bearing_deg(&o, &Point2::new(-1.0, 0.0)) - 270.0).abs() < 1e-12);
        assert!((bearing_difference_deg(350.0, 10.0) - 20.0).abs() < 1e-12);
        assert!((bearing_difference_deg(10.0, 350.0) - 20.0).abs() < 1e-12);
    }
}
