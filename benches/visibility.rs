//! Viewshed kernels: one observer, the cells within radius 25, 50, 100 and 200 cells, the exact
//! reference (R3) against the production viewshed (`ProductionViewshed`, the horizon propagation) and the
//! ray sweep (`RayViewshed`), side by side in one run.
//!
//! Terrains: the shared jacksboro DEM (330 x 330, 90 m, rough ridges) with the observer at its
//! centre; for radius 200, which does not fit in it, the DEM mirrored into a 660 x 660 tiling
//! (reflected copies, so the terrain stays continuous) with the observer at its centre; and the
//! same DEM at rover scale (every length divided by 180: 0.5 m cells, 4.6 m of relief, the scale of
//! a rover's site, which the data's README allows since visibility is scale-free), mirrored the
//! same way for radius 200; and the
//! built-in synthetic crater site (`synthetic:craters?seed=7&size=512&cell=0.5`, 4 m relief).
//! Mast 1.5 m, target height 0. Before timing, each case prints the sweep's agreement with R3
//! and the share of cells it answered exactly (near the eye, or a tie R3 decides).

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use covrank_component::engine::grid::{Grid, GridGeometry};
use covrank_component::engine::terrain::{SyntheticSite, read_raw_f32, shrink_lengths};
use covrank_component::engine::visibility::{
    ProductionViewshed, RayViewshed, ReferenceR3, SightOrigin, Viewshed, ViewshedRequest,
};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

const RADII: [usize; 4] = [25, 50, 100, 200];

fn jacksboro() -> Grid<f32> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/jacksboro_tm_90m_330x330.f32");
    read_raw_f32(&p).expect("shared jacksboro DEM")
}

/// `t` mirrored into a 2 x 2 tiling (each copy reflected so neighbouring edges match).
fn mirrored(t: &Grid<f32>) -> Grid<f32> {
    let (rows, cols) = (t.rows(), t.cols());
    let g = t.geometry();
    let geometry = GridGeometry::new(2 * rows, 2 * cols, g.cell_size, g.origin_x, g.origin_y).expect("geometry");
    let data = (0..4 * rows * cols)
        .map(|i| {
            let (r, c) = (i / (2 * cols), i % (2 * cols));
            let r = if r < rows { r } else { 2 * rows - 1 - r };
            let c = if c < cols { c } else { 2 * cols - 1 - c };
            t.at(r, c)
        })
        .collect();
    Grid::from_vec(geometry, data).expect("grid")
}

/// The request for the cells within `radius` cells of the centre of cell (r, c).
fn request(t: &Grid<f32>, r: usize, c: usize, radius: usize) -> ViewshedRequest {
    let g = t.geometry();
    let p = g.cell_center(r, c);
    let origin = SightOrigin::standing_at(t, &p, 1.5).expect("observer");
    let window = g.window_within(&p, radius as f64 * g.cell_size).expect("window");
    assert_eq!(window.rows, 2 * radius + 1, "radius {radius} does not fit around ({r}, {c})");
    ViewshedRequest { origin, target_height: 0.0, max_distance_cells: radius as f64, window }
}

fn report_agreement(label: &str, t: &Grid<f32>, req: &ViewshedRequest) {
    let mut a = vec![0u8; req.window.len()];
    ReferenceR3::new().compute(t, req, &mut a).expect("valid");
    let n = a.iter().filter(|&&v| v != 2).count();
    let agree = |b: &[u8]| 100.0 * a.iter().zip(b).filter(|(x, y)| x == y && **x != 2).count() as f64 / n as f64;
    let mut b = vec![0u8; req.window.len()];
    let mut sweep = ProductionViewshed::new();
    sweep.compute(t, req, &mut b).expect("valid");
    let st = sweep.stats();
    let mut c = vec![0u8; req.window.len()];
    let mut rays = RayViewshed::new();
    rays.compute(t, req, &mut c).expect("valid");
    let rs = rays.stats();
    eprintln!(
        "agreement {label}: sweep {:.3} % of {n} cells, {:.2} % answered exactly (near the eye, ties); rays {:.3} %, \
         {:.2} % re-tested",
        agree(&b),
        100.0 * st.exact as f64 / st.cells as f64,
        agree(&c),
        100.0 * rs.exact as f64 / rs.cells as f64,
    );
}

fn bench_terrain(c: &mut Criterion, name: &str, small: &Grid<f32>, large: &Grid<f32>) {
    let mut group = c.benchmark_group(format!("viewshed/{name}"));
    for radius in RADII {
        // the smaller terrain when the disc fits in it
        let t = if small.rows() / 2 > radius && small.cols() / 2 > radius { small } else { large };
        let req = request(t, t.rows() / 2, t.cols() / 2, radius);
        report_agreement(&format!("{name} r={radius} ({}x{})", t.rows(), t.cols()), t, &req);
        let mut out = vec![0u8; req.window.len()];
        let mut r3 = ReferenceR3::new();
        group.bench_with_input(BenchmarkId::new("r3", radius), &req, |b, req| {
            b.iter(|| r3.compute(black_box(t), black_box(req), &mut out).expect("valid"))
        });
        let mut rays = RayViewshed::new();
        group.bench_with_input(BenchmarkId::new("rays", radius), &req, |b, req| {
            b.iter(|| rays.compute(black_box(t), black_box(req), &mut out).expect("valid"))
        });
        let mut sweep = ProductionViewshed::new();
        group.bench_with_input(BenchmarkId::new("sweep", radius), &req, |b, req| {
            b.iter(|| sweep.compute(black_box(t), black_box(req), &mut out).expect("valid"))
        });
    }
    group.finish();
}

fn viewsheds(c: &mut Criterion) {
    let j = jacksboro();
    let j2 = mirrored(&j);
    bench_terrain(c, "jacksboro", &j, &j2);
    let shrink = |t: &Grid<f32>| shrink_lengths(t, 180.0).expect("rover scale");
    let (jr, jr2) = (shrink(&j), shrink(&j2));
    bench_terrain(c, "jacksboro-rover-scale", &jr, &jr2);
    let site = SyntheticSite::parse("synthetic:craters?seed=7&size=512&cell=0.5").expect("spec").generate();
    bench_terrain(c, "synthetic-craters", &site, &site);
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = viewsheds
}
criterion_main!(benches);
