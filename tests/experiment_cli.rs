//! `covrank experiment fig11 --quick` run as a separate process: the CSVs have the expected
//! columns and sane values (finite, in range, correlation 1 at the finest resolution), the plots
//! are written, the problem-set results repeat for the same seed, and bad input fails clearly.

mod common;

use std::collections::HashMap;
use std::path::Path;
use std::process::Output;

use common::{TempDir, covrank};

fn quick(out: &Path, seed: &str) -> Output {
    let out = out.to_str().expect("utf-8 temp path");
    let o = covrank(&["experiment", "fig11", "--quick", "--out", out, "--seed", seed]);
    assert!(o.status.success(), "fig11 --quick failed: {}", String::from_utf8_lossy(&o.stderr));
    o
}

/// A CSV as its header and rows of named fields.
fn csv(path: &Path) -> (Vec<String>, Vec<HashMap<String, String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().expect("a header").split(',').map(str::to_string).collect();
    let rows = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), header.len(), "{}: row {l:?} has the wrong number of fields", path.display());
            header.iter().cloned().zip(f.into_iter().map(str::to_string)).collect()
        })
        .collect();
    (header, rows)
}

fn num(row: &HashMap<String, String>, key: &str) -> f64 {
    let v: f64 = row[key].parse().unwrap_or_else(|e| panic!("{key}={:?}: {e}", row[key]));
    assert!(v.is_finite(), "{key} = {v} is not finite");
    v
}

#[test]
fn quick_run_writes_sane_csvs_and_plots() {
    let dir = TempDir::new("experiment-sane");
    let o = quick(dir.path(), "5");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("Fig. 11") && stdout.contains("rho"), "no summary table: {stdout}");

    let (h, a) = csv(&dir.join("fig11a.csv"));
    assert_eq!(
        h,
        [
            "k",
            "cell_m",
            "instrument",
            "block_cells",
            "init_median_us",
            "contribution_median_us",
            "init_samples",
            "contribution_samples",
            "exact_r3_fraction"
        ]
    );
    // 5 resolutions x 2 instruments
    assert_eq!(a.len(), 10);
    for r in &a {
        assert!(["navcam", "pancam"].contains(&r["instrument"].as_str()));
        assert!((num(r, "cell_m") - 0.1 * num(r, "k")).abs() < 1e-9);
        assert!(num(r, "block_cells") >= 1.0);
        assert!(num(r, "init_median_us") > 0.0 && num(r, "contribution_median_us") > 0.0);
        assert!(num(r, "init_samples") >= 3.0 && num(r, "contribution_samples") >= 3.0);
        assert!((0.0..=1.0).contains(&num(r, "exact_r3_fraction")));
    }
    // blocks shrink as k^2: at k = 1 a navcam block (r2 = 9 m) is ~181 x 181 cells
    let nav1 = a.iter().find(|r| r["k"] == "1" && r["instrument"] == "navcam").expect("k = 1 navcam");
    assert!((30_000.0..34_000.0).contains(&num(nav1, "block_cells")), "{}", nav1["block_cells"]);

    let (h, b) = csv(&dir.join("fig11b.csv"));
    assert_eq!(h, ["k", "cell_m", "observations", "planned", "sets", "rank_median_us", "build_median_ms"]);
    assert_eq!(b.len(), 5);
    for r in &b {
        assert_eq!((num(r, "observations"), num(r, "planned"), num(r, "sets")), (5.0, 3.0, 3.0));
        assert!(num(r, "rank_median_us") > 0.0 && num(r, "build_median_ms") > 0.0);
    }

    let (h, c) = csv(&dir.join("fig11c.csv"));
    assert_eq!(
        h,
        [
            "k",
            "cell_m",
            "observations",
            "sets",
            "spearman_mean",
            "spearman_min",
            "kendall_tau_b_mean",
            "kendall_tau_b_min",
            "top_agreement"
        ]
    );
    let ks: Vec<f64> = c.iter().map(|r| num(r, "k")).collect();
    assert_eq!(ks, [1.0, 2.0, 4.0, 10.0, 40.0]);
    for r in &c {
        for key in ["spearman_mean", "spearman_min", "kendall_tau_b_mean", "kendall_tau_b_min"] {
            assert!((-1.0..=1.0).contains(&num(r, key)), "{key} = {}", r[key]);
        }
        assert!(num(r, "spearman_min") <= num(r, "spearman_mean") + 1e-9);
        assert!((0.0..=1.0).contains(&num(r, "top_agreement")));
    }
    let finest = &c[0];
    for key in ["spearman_mean", "spearman_min", "kendall_tau_b_mean", "kendall_tau_b_min", "top_agreement"] {
        assert_eq!(num(finest, key), 1.0, "{key} at the finest resolution");
    }

    let (h, sets) = csv(&dir.join("fig11c_sets.csv"));
    assert_eq!(h, ["set", "k", "cell_m", "spearman", "kendall_tau_b", "top_finest", "top", "build_ms", "rank_us"]);
    assert_eq!(sets.len(), 3 * 5);
    // the per-set rows average to the table
    for r in &c {
        let at_k: Vec<f64> = sets.iter().filter(|s| s["k"] == r["k"]).map(|s| num(s, "spearman")).collect();
        let mean = at_k.iter().sum::<f64>() / at_k.len() as f64;
        assert!((mean - num(r, "spearman_mean")).abs() < 1e-5, "k = {}", r["k"]);
        let agree = sets.iter().filter(|s| s["k"] == r["k"] && s["top"] == s["top_finest"]).count();
        assert!((agree as f64 / 3.0 - num(r, "top_agreement")).abs() < 1e-5);
    }

    for name in ["fig11a.svg", "fig11b.svg", "fig11c.svg"] {
        let s = std::fs::read_to_string(dir.join(name)).expect("svg written");
        assert!(s.starts_with("<svg ") && s.trim_end().ends_with("</svg>"), "{name} is not an SVG document");
        assert!(s.contains("<polyline"), "{name} draws no line");
    }
}

#[test]
fn the_same_seed_gives_the_same_rankings() {
    let (d1, d2) = (TempDir::new("experiment-seed1"), TempDir::new("experiment-seed2"));
    quick(d1.path(), "11");
    quick(d2.path(), "11");
    let c1 = std::fs::read_to_string(d1.join("fig11c.csv")).expect("written");
    let c2 = std::fs::read_to_string(d2.join("fig11c.csv")).expect("written");
    assert_eq!(c1, c2, "fig11c.csv depends only on the seed");
    // per-set correlations and top picks too (the timing columns are measurements)
    let strip = |t: &str| t.lines().map(|l| l.split(',').take(7).collect::<Vec<_>>().join(",")).collect::<Vec<_>>();
    let s1 = std::fs::read_to_string(d1.join("fig11c_sets.csv")).expect("written");
    let s2 = std::fs::read_to_string(d2.join("fig11c_sets.csv")).expect("written");
    assert_eq!(strip(&s1), strip(&s2));
}

#[test]
fn bad_counts_are_refused_with_a_message() {
    let dir = TempDir::new("experiment-bad");
    let out = dir.str();
    let o = covrank(&["experiment", "fig11", "--quick", "--out", out, "--sets", "0"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--sets 0"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = covrank(&["experiment", "fig11", "--quick", "--out", out, "--observations", "1"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--observations 1"));
    assert!(!dir.join("fig11c.csv").exists(), "nothing is written on bad input");
}
