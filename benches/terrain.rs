//! Terrain input kernels: synthetic site generation, downsampling, GeoTIFF read and write.
//!
//! `cargo bench --bench terrain`. Results and the machine go to BENCHMARKS.md.

use std::hint::black_box;
use std::path::Path;

use covrank_component::engine::terrain::{self, SyntheticSite, geotiff};
use criterion::{Criterion, criterion_group, criterion_main};

fn synthetic(c: &mut Criterion) {
    let mut g = c.benchmark_group("terrain/synthetic");
    for spec in ["synthetic:craters?seed=7&size=512&cell=0.5", "synthetic:craters?seed=7&size=1024&cell=0.5"] {
        let site = SyntheticSite::parse(spec).expect("valid spec");
        let n = site.geometry().rows;
        g.bench_function(format!("generate_{n}"), |b| b.iter(|| black_box(site.generate())));
    }
    g.finish();
}

fn downsample(c: &mut Criterion) {
    let site = SyntheticSite::parse("synthetic:craters?seed=7&size=1024&cell=0.5").expect("valid spec");
    let grid = site.generate();
    let mut g = c.benchmark_group("terrain/downsample_1024");
    for k in [2usize, 4, 8] {
        g.bench_function(format!("k{k}"), |b| b.iter(|| black_box(terrain::downsample(&grid, k).expect("k >= 1"))));
    }
    g.finish();
}

fn geotiff_io(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("covrank-bench-terrain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/jacksboro_tm_90m_330x330.tif");
    let grid = SyntheticSite::parse("synthetic:craters?seed=7&size=1024").expect("valid spec").generate();
    let deflate = dir.join("site_deflate.tif");
    let plain = dir.join("site_none.tif");
    geotiff::write_geotiff_f32(&deflate, &grid).expect("write");
    geotiff::write_geotiff_f32_with(&plain, &grid, geotiff::GeoTiffCompression::None).expect("write");

    let mut g = c.benchmark_group("terrain/geotiff");
    g.bench_function("read_jacksboro_330_uncompressed", |b| {
        b.iter(|| black_box(geotiff::read_geotiff(&shared).expect("reads")))
    });
    g.bench_function("read_1024_uncompressed", |b| b.iter(|| black_box(geotiff::read_geotiff(&plain).expect("reads"))));
    g.bench_function("read_1024_deflate", |b| b.iter(|| black_box(geotiff::read_geotiff(&deflate).expect("reads"))));
    g.bench_function("write_1024_deflate", |b| {
        b.iter(|| geotiff::write_geotiff_f32(&deflate, black_box(&grid)).expect("write"))
    });
    g.finish();
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = synthetic, downsample, geotiff_io
}
criterion_main!(benches);
