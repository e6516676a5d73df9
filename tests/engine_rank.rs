//! `covrank rank` on the shipped example scenario: text and JSON output.

mod common;

use common::{covrank, covrank_command, example_scenario};

fn rank(args: &[&str]) -> std::process::Output {
    covrank_command()
        .args(["rank", "--scenario"])
        .arg(example_scenario("small.toml"))
        .args(args)
        .output()
        .expect("covrank runs")
}

#[test]
fn json_has_exactly_the_documented_keys_and_orders() {
    let out = rank(&["--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let obj = v.as_object().expect("an object");
    let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(keys, ["executed_score", "pending", "pending_score", "requested", "upper_bound"]);
    let e = v["executed_score"].as_f64().expect("number");
    let p = v["pending_score"].as_f64().expect("number");
    let ub = v["upper_bound"].as_f64().expect("number");
    assert!(e > 0.0 && p > e, "one executed and several planned panoramas: E = {e}, P = {p}");
    let requested = v["requested"].as_array().expect("array");
    let pending = v["pending"].as_array().expect("array");
    let ids = |a: &Vec<serde_json::Value>| a.iter().map(|x| x["id"].as_u64().expect("id")).collect::<Vec<_>>();
    let mut r = ids(requested);
    r.sort_unstable();
    assert_eq!(r, [5, 6, 7, 8]);
    let mut q = ids(pending);
    q.sort_unstable();
    assert_eq!(q, [3, 4], "committed 2 is not sheddable");
    let c = |a: &Vec<serde_json::Value>| a.iter().map(|x| x["contribution"].as_f64().expect("c")).collect::<Vec<_>>();
    let rc = c(requested);
    assert!(rc.windows(2).all(|w| w[0] >= w[1]), "requested highest first: {rc:?}");
    let pc = c(pending);
    assert!(pc.windows(2).all(|w| w[0] <= w[1]), "pending lowest first: {pc:?}");
    assert!((ub - (p + rc[0])).abs() < 1e-9, "k = 1 bound is P + the best contribution");
    for x in requested.iter().chain(pending) {
        assert_eq!(x.as_object().expect("entry").len(), 2, "entries hold id and contribution only");
    }
}

#[test]
fn text_output_names_scores_and_rankings() {
    let out = rank(&["--k", "2", "--rank-by", "per-unit-cost", "--shed-mode", "removal-loss"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = String::from_utf8(out.stdout).expect("utf-8");
    assert!(s.contains("executed score") && s.contains("pending score") && s.contains("upper bound (k=2)"), "{s}");
    assert!(s.contains("requested (highest") && s.contains("pending (lowest"), "{s}");
}

#[test]
fn a_missing_scenario_is_a_clear_error() {
    let out = covrank(&["rank", "--scenario", "/nonexistent/x.toml"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/x.toml"));
}
