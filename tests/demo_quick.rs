//! Runs a short `covrank demo --quick` through the built binary and checks what it wrote: the
//! pictures decode, coverage rises, resources stay within their limits, and every observation
//! went through legal lifecycle transitions (Fig. 3) and ended executed or requested.

mod common;

use std::path::Path;

use common::{TempDir, covrank_command, example_scenario};

fn decode_png(p: &Path) -> (u32, u32) {
    let f = std::fs::File::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let dec = png::Decoder::new(std::io::BufReader::new(f));
    let mut r = dec.read_info().expect("png header");
    let mut buf = vec![0; r.output_buffer_size().expect("buffer size")];
    let info = r.next_frame(&mut buf).expect("png frame");
    // not a blank picture
    let first = &buf[0..3];
    assert!(buf.chunks(3).any(|px| px != first), "{} is a single colour", p.display());
    (info.width, info.height)
}

fn legal(from: Option<&str>, to: Option<&str>) -> bool {
    matches!(
        (from, to),
        (None, Some("requested"))
            | (Some("requested"), Some("pending"))
            | (Some("pending"), Some("requested"))
            | (Some("pending"), Some("committed"))
            | (Some("committed"), Some("executed"))
            | (Some("committed"), Some("requested"))
            | (Some("requested" | "pending" | "committed"), None)
    )
}

#[test]
fn quick_demo_writes_pictures_and_a_consistent_summary() {
    let out = TempDir::new("demo-quick");
    let status = covrank_command()
        .args(["demo", "--quick", "--in-process", "--out"])
        .arg(out.path())
        .output()
        .expect("covrank runs");
    assert!(status.status.success(), "demo failed: {}", String::from_utf8_lossy(&status.stderr));
    let stdout = String::from_utf8_lossy(&status.stdout);
    assert!(stdout.contains("pictures:"), "{stdout}");

    for name in ["terrain.png", "priority.png", "coverage_mid.png", "coverage_final.png", "timeline.png"] {
        let (w, h) = decode_png(&out.join(name));
        assert!(w >= 400 && h >= 300, "{name} is {w}x{h}");
    }
    assert!(out.join("summary.txt").exists() && out.join("timeline.csv").exists());

    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary")).expect("json");
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} missing"));

    // coverage rises over the run
    let samples = v["samples"].as_array().expect("samples");
    let score = |s: &serde_json::Value| s["executed_score"].as_f64().expect("score");
    assert_eq!(score(&samples[0]), 0.0);
    assert!(score(samples.last().expect("last")) > 0.0);
    assert!(f("coverage_true_terrain") > 0.0);
    let executed = v["executed"].as_u64().expect("executed");
    assert!(executed >= 2, "only {executed} observations executed");

    // resources within limits
    assert!(f("battery_min_wh") >= 0.0);
    assert!(f("battery_min_wh") >= 0.05 * f("battery_wh") - 1e-6, "below the rover's hard floor");
    assert!(f("data_mbit") <= f("data_capacity_mbit") + 1e-6);
    assert!(f("mission_time_used_s") <= f("mission_duration_s") + 1e-6);
    for s in samples {
        assert!(s["energy_wh"].as_f64().expect("energy") <= f("battery_wh") + 1e-6);
    }

    // lifecycle: every transition legal, every observation ends executed or requested
    let mut now = std::collections::BTreeMap::new();
    for h in v["history"].as_array().expect("history") {
        let id = h["id"].as_u64().expect("id");
        let to = h["state"].as_str();
        let from = now.get(&id).copied().flatten();
        assert!(legal(from, to), "observation {id}: {from:?} -> {to:?}");
        now.insert(id, to);
    }
    let finals = v["final_states"].as_array().expect("final states");
    assert_eq!(finals.len() as u64, v["candidates"].as_u64().expect("candidates"));
    let mut n_exec = 0;
    for s in finals {
        let id = s["id"].as_u64().expect("id");
        let st = s["state"].as_str().expect("state");
        assert!(st == "executed" || st == "requested", "{id} ended {st}");
        assert_eq!(now.get(&id).copied().flatten(), Some(st), "{id}: history and final state disagree");
        n_exec += usize::from(st == "executed");
    }
    assert_eq!(n_exec as u64, executed);
    assert_eq!(v["planner"]["events_refused"].as_u64(), Some(0));
}

fn mean_coverage(table: &str, strategy: &str) -> f64 {
    let line =
        table.lines().find(|l| l.starts_with(strategy)).unwrap_or_else(|| panic!("no {strategy} row in\n{table}"));
    line.split_whitespace().nth(1).and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("bad row {line}"))
}

#[test]
fn coverage_planner_beats_the_baselines_on_the_quick_site_and_a_scenario_file() {
    let scenario = example_scenario("demo_small.toml");
    for extra in [vec!["--quick".to_string()], vec!["--scenario".to_string(), scenario.display().to_string()]] {
        let out = TempDir::new("demo-compare");
        let o = covrank_command()
            .args(["demo", "--in-process", "--compare", "--seeds", "3", "--out"])
            .arg(out.path())
            .args(&extra)
            .output()
            .expect("covrank runs");
        assert!(o.status.success(), "demo failed: {}", String::from_utf8_lossy(&o.stderr));
        let table = std::fs::read_to_string(out.join("compare.txt")).expect("compare.txt");
        let coverage = mean_coverage(&table, "coverage");
        for baseline in ["priority", "nearest", "random"] {
            let b = mean_coverage(&table, baseline);
            assert!(coverage > b, "{extra:?}: coverage {coverage} <= {baseline} {b}\n{table}");
        }
    }
}
