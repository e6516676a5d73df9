//! One test body, both viewsheds: [`ReferenceR3`] and [`SweepViewshed`] through [`Viewshed`].

use std::path::Path;

use super::*;
use crate::engine::grid::GridGeometry;
use crate::engine::terrain::read_raw_f32;

fn dem(name: &str) -> Grid<f32> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data").join(format!("{name}.f32"));
    read_raw_f32(&p).expect("shared DEM reads")
}

#[test]
fn experiment_agreement() {
    for (name, scale) in [
        ("volcano_maungawhau_10m", 1.0f32),
        ("bci_bei_elev_5m", 1.0),
        ("jacksboro_tm_90m_330x330", 1.0),
        ("jacksboro_tm_90m_330x330", 0.01),
    ] {
        let mut t = dem(name);
        for v in t.data_mut() {
            *v *= scale;
        }
        let g = *t.geometry();
        let mut seed = 12345u64;
        let mut tot = 0usize;
        let mut agree = 0usize;
        let mut exact = 0usize;
        let mut worst = 1.0f64;
        let mut sw = SweepViewshed::with_uncertainty_factor(
            std::env::var("UF").ok().and_then(|v| v.parse().ok()).unwrap_or(1.0),
        );
        let mut r3 = ReferenceR3::new();
        for _ in 0..12 {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let fr = ((seed >> 33) as f64 / (1u64 << 31) as f64) * (g.rows as f64 - 1.0);
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let fc = ((seed >> 33) as f64 / (1u64 << 31) as f64) * (g.cols as f64 - 1.0);
            let r = fr as usize;
            let c = fc as usize;
            let o = SightOrigin { row: fr, col: fc, z: t.at(r.min(g.rows - 1), c) as f64 + 1.5 };
            let o = SightOrigin {
                z: t.at(((fr + 0.5).floor() as usize).min(g.rows - 1), ((fc + 0.5).floor() as usize).min(g.cols - 1))
                    as f64
                    + 1.5,
                ..o
            };
            let rad = if g.rows > 200 { 100.0 } else { f64::INFINITY };
            let req =
                ViewshedRequest { origin: o, target_height: 0.0, max_distance_cells: rad, window: g.full_window() };
            let mut a = vec![0u8; g.len()];
            let mut b = vec![0u8; g.len()];
            r3.compute(&t, &req, &mut a).unwrap();
            sw.compute(&t, &req, &mut b).unwrap();
            let n = a.iter().filter(|&&v| v != 2).count();
            let ag = a.iter().zip(&b).filter(|(x, y)| x == y && **x != 2).count();
            worst = worst.min(ag as f64 / n as f64);
            tot += n;
            agree += ag;
            exact += sw.stats().exact;
        }
        eprintln!(
            "{name} x{scale}: agree {:.4}% worst {:.4}% exact {:.2}%",
            100.0 * agree as f64 / tot as f64,
            100.0 * worst,
            100.0 * exact as f64 / tot as f64
        );
    }
    let _ = GridGeometry::new(1, 1, 1.0, 0.0, 0.0);
}

#[test]
fn experiment_timing() {
    let t = dem("jacksboro_tm_90m_330x330");
    let g = *t.geometry();
    for rad in [25.0, 50.0, 100.0f64] {
        let o = SightOrigin { row: 165.0, col: 165.0, z: t.at(165, 165) as f64 + 1.5 };
        let p = g.cell_center(165, 165);
        let w = g.window_within(&p, rad * g.cell_size).unwrap();
        let req = ViewshedRequest { origin: o, target_height: 0.0, max_distance_cells: rad, window: w };
        let mut out = vec![0u8; w.len()];
        let mut sw = SweepViewshed::with_uncertainty_factor(
            std::env::var("UF").ok().and_then(|v| v.parse().ok()).unwrap_or(1.0),
        );
        let mut r3 = ReferenceR3::new();
        let n = 50;
        let t0 = std::time::Instant::now();
        for _ in 0..n {
            sw.compute(&t, &req, &mut out).unwrap();
        }
        let ts = t0.elapsed().as_secs_f64() / n as f64;
        let t0 = std::time::Instant::now();
        for _ in 0..5 {
            r3.compute(&t, &req, &mut out).unwrap();
        }
        let tr = t0.elapsed().as_secs_f64() / 5.0;
        eprintln!(
            "rad {rad}: sweep {:.3} ms r3 {:.3} ms ratio {:.1} stats {:?}",
            ts * 1e3,
            tr * 1e3,
            tr / ts,
            sw.stats()
        );
    }
}
