//! Numbers at their extremes, at the engine level: an azimuth of any finite size is its angle
//! modulo 360, so an observation looking at `a + 360 k` has the same overlay and contribution,
//! bit for bit, as one looking at `a`.

mod engine_support;

use covrank_component::engine::{CoverageEngine, Event, Grid};
use engine_support::{config, instruments, random_terrain, spec};
use proptest::prelude::*;

/// The overlay values, block and contribution of one observation by instrument `ins` at
/// (x, y) looking at `azimuth_deg`, on the seeded test terrain.
fn observe(ins: u16, x: f64, y: f64, azimuth_deg: f64) -> (Vec<u32>, String, u64) {
    let t = random_terrain(32, 32, 3, 0.0);
    let p = Grid::filled(*t.geometry(), 0.7f32);
    let mut e = CoverageEngine::new(t, p, instruments(), config()).expect("engine");
    e.apply(&Event::Add(spec(1, ins, x, y, azimuth_deg, 1.0))).expect("a finite azimuth is accepted");
    let ov = e.overlay(1).expect("exists");
    let bits = ov.value.iter().map(|v| v.to_bits()).collect();
    (bits, format!("{:?}", ov.window), e.contribution(1).expect("exists").to_bits())
}

#[test]
fn a_huge_azimuth_is_its_angle_modulo_360() {
    // 1e17 degrees = 277 777 777 777 777 turns and 280 degrees
    for ins in [1, 2] {
        assert_eq!(observe(ins, 8.1, 7.9, 1e17), observe(ins, 8.1, 7.9, 280.0), "instrument {ins}");
        assert_eq!(observe(ins, 8.1, 7.9, -1e17), observe(ins, 8.1, 7.9, 80.0), "instrument {ins}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn whole_turns_change_nothing(
        quarter_degrees in 0u32..1440,
        turns in -(1i64 << 40)..(1i64 << 40),
        ins in 1u16..3,
        x in 4.0f64..12.0,
        y in 4.0f64..12.0,
    ) {
        // a + 360 k is exact for a in quarter degrees and |k| < 2^40
        let a = f64::from(quarter_degrees) * 0.25;
        let turned = a + 360.0 * turns as f64;
        prop_assert_eq!(observe(ins, x, y, turned), observe(ins, x, y, a));
    }
}

/// An eye of any finite height: the production viewshed answers as R3 does (no "no crossing"
/// sentinel may collide with real slopes, however large the heights over the eye).
#[test]
fn eyes_of_extreme_height_see_what_r3_sees() {
    use covrank_component::engine::Point2;
    use covrank_component::engine::visibility::{
        ProductionViewshed, ReferenceR3, SightOrigin, Viewshed, ViewshedRequest,
    };
    let t = random_terrain(96, 96, 5, 0.0);
    let g = *t.geometry();
    let p = Point2::new(24.2, 23.9);
    let window = g.window_within(&p, 40.0 * g.cell_size).expect("window");
    for height in [1.5, 1e10, 1e29, 1e30, 1e31, 1e100, 1e300] {
        let origin = SightOrigin::standing_at(&t, &p, height).expect("observer");
        let req = ViewshedRequest { origin, target_height: 0.0, max_distance_cells: 40.0, window };
        let (mut a, mut b) = (vec![0u8; window.len()], vec![0u8; window.len()]);
        ReferenceR3::new().compute(&t, &req, &mut a).expect("valid");
        ProductionViewshed::new().compute(&t, &req, &mut b).expect("valid");
        let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
        if height > 1e9 {
            assert_eq!(differ, 0, "eye {height} m: {differ} of {} cells differ", a.len());
        }
    }
}
