//! One viewshed, `reps` times, for instruction counts under callgrind (load-independent):
//! `valgrind --tool=callgrind target/release/examples/visibility_count <jacksboro|jacksboro-rover-scale|craters|rover> <r3|rays|sweep> <radius|inf> <reps>`;
//! the difference between two `reps` divided by their difference is the cost of one observer
//! (`rover` is the GDAL comparison's rover-scale site, 1024 x 1024 cells of 0.25 m).

use std::path::Path;

use covrank_component::engine::terrain::{SyntheticSite, read_raw_f32, shrink_lengths};
use covrank_component::engine::visibility::{
    ProductionViewshed, RayViewshed, ReferenceR3, SightOrigin, Viewshed, ViewshedRequest,
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 5 {
        eprintln!(
            "usage: visibility_count <jacksboro|jacksboro-rover-scale|craters|rover> <r3|rays|sweep> <radius|inf> <reps>"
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
        "rover" => SyntheticSite::parse("synthetic:craters?seed=7&size=1024&cell=0.25").expect("spec").generate(),
        _ => SyntheticSite::parse("synthetic:craters?seed=7&size=512&cell=0.5").expect("spec").generate(),
    };
    let radius: f64 = args[3].parse().expect("radius");
    let reps: usize = args[4].parse().expect("reps");
    let g = t.geometry();
    let p = g.cell_center(t.rows() / 2, t.cols() / 2);
    let origin = SightOrigin::standing_at(&t, &p, 1.5).expect("observer");
    let window =
        if radius.is_finite() { g.window_within(&p, radius * g.cell_size).expect("window") } else { g.full_window() };
    let req = ViewshedRequest { origin, target_height: 0.0, max_distance_cells: radius, window };
    let mut v: Box<dyn Viewshed> = match args[2].as_str() {
        "r3" => Box::new(ReferenceR3::new()),
        "rays" => Box::new(RayViewshed::new()),
        _ => Box::new(ProductionViewshed::new()),
    };
    let mut out = vec![0u8; window.len()];
    for _ in 0..reps {
        v.compute(&t, &req, &mut out).expect("valid");
    }
    // the answer, so the work cannot be optimised away
    std::process::exit(i32::from(out.iter().all(|&x| x == 0)));
}
