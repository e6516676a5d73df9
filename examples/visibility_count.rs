//! One viewshed, `reps` times, for instruction counts under callgrind (load-independent):
//! `valgrind --tool=callgrind target/release/examples/visibility_count <terrain> <r3|rays|sweep|sweep2> <radius|inf> <reps>`;
//! the difference between two `reps` divided by their difference is the cost of one observer.
//! `<terrain>`: `jacksboro`, `jacksboro-rover-scale`, `craters`, `rover` (the GDAL comparison's
//! rover-scale site, 1024 x 1024 cells of 0.25 m), or a GeoTIFF path; for a GeoTIFF (and `rover`
//! with `-gdal` appended) each rep runs the GDAL comparison's 8 seeded observers
//! (`benches/gdal_viewshed.rs`), so a rep is 8 observers. `sweep2`: the production viewshed on
//! two threads.

use std::path::Path;

use covrank_component::engine::Threads;
use covrank_component::engine::grid::Grid;
use covrank_component::engine::math::Point2;
use covrank_component::engine::terrain::{SyntheticSite, read_geotiff, read_raw_f32, shrink_lengths};
use covrank_component::engine::visibility::{
    ProductionViewshed, RayViewshed, ReferenceR3, SightOrigin, Viewshed, ViewshedRequest,
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 5 {
        eprintln!(
            "usage: visibility_count <jacksboro|jacksboro-rover-scale|craters|rover|rover-gdal|DEM.tif> <r3|rays|sweep|sweep2> <radius|inf> <reps>"
        );
        std::process::exit(2);
    }
    let t = match args[1].as_str() {
        "jacksboro" => {
            read_raw_f32(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/jacksboro_tm_90m_330x330.f32"))
                .expect("shared jacksboro DEM")
        }
        // the same DEM at rover scale: every length / 180 (0.5 m cells), as in benches/visibility.rs
        "jacksboro-rover-scale" => shrink_lengths(
            &read_raw_f32(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/jacksboro_tm_90m_330x330.f32"))
                .expect("shared jacksboro DEM"),
            180.0,
        )
        .expect("rover scale"),
        "rover" | "rover-gdal" => {
            SyntheticSite::parse("synthetic:craters?seed=7&size=1024&cell=0.25").expect("spec").generate()
        }
        "craters" => SyntheticSite::parse("synthetic:craters?seed=7&size=512&cell=0.5").expect("spec").generate(),
        path => read_geotiff(Path::new(path)).expect("a GeoTIFF DEM"),
    };
    let seeded = args[1].ends_with(".tif") || args[1] == "rover-gdal";
    let radius: f64 = args[3].parse().expect("radius");
    let reps: usize = args[4].parse().expect("reps");
    let g = t.geometry();
    let points = if seeded { observers(&t, 17) } else { vec![g.cell_center(t.rows() / 2, t.cols() / 2)] };
    let requests: Vec<ViewshedRequest> = points
        .iter()
        .map(|p| {
            let origin = SightOrigin::standing_at(&t, p, 1.5).expect("observer");
            let window = g.full_window();
            let req = ViewshedRequest { origin, target_height: 0.0, max_distance_cells: radius, window };
            // as the engine and the GDAL comparison ask: the cells that can be within range
            ViewshedRequest { window: req.in_range_window().expect("the eye is in range"), ..req }
        })
        .collect();
    let mut v: Box<dyn Viewshed> = match args[2].as_str() {
        "r3" => Box::new(ReferenceR3::new()),
        "rays" => Box::new(RayViewshed::new()),
        "sweep2" => Box::new(ProductionViewshed::with_threads(Threads::count(2))),
        _ => Box::new(ProductionViewshed::new()),
    };
    let mut outs: Vec<Vec<u8>> = requests.iter().map(|r| vec![0u8; r.window.len()]).collect();
    for _ in 0..reps {
        for (req, out) in requests.iter().zip(&mut outs) {
            v.compute(&t, req, out).expect("valid");
        }
    }
    // the answer, so the work cannot be optimised away
    std::process::exit(i32::from(outs.iter().flatten().all(|&x| x == 0)));
}

/// The GDAL comparison's observers: seeded cell centres of known ground, two cells in from the
/// edges (as `benches/gdal_viewshed.rs`).
fn observers(t: &Grid<f32>, seed: u64) -> Vec<Point2> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let g = t.geometry();
    let mut out = Vec::new();
    while out.len() < 8 {
        let (r, c) = (rng.random_range(2..g.rows - 2), rng.random_range(2..g.cols - 2));
        if t.at(r, c).is_finite() {
            out.push(g.cell_center(r, c));
        }
    }
    out
}
