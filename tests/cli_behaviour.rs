//! The command line as a user meets it, run as a separate process: every bad input is answered by
//! one `error:` message on stderr and exit code 1 (no backtrace even with `RUST_BACKTRACE=1`, no
//! cause printed twice), nothing is written on bad input, `version` prints on stdout, help texts
//! list the accepted values, `rank` heads its lists by the ranking mode, logging follows `-v` /
//! `-q` / `RUST_LOG`, and a closed stdout ends a command quietly.

mod common;

use std::process::{Output, Stdio};

use common::{TempDir, covrank_command, data, example_scenario};

/// Runs covrank with `RUST_BACKTRACE=1` (a backtrace must never reach the user).
fn run(args: &[&str]) -> Output {
    covrank_command().args(args).env("RUST_BACKTRACE", "1").env_remove("RUST_LOG").output().expect("covrank runs")
}

/// `covrank viewshed --dem <dem> --x <x> --y <y> <extra>... --out <out>`.
fn viewshed(dem: &str, (x, y): (&str, &str), extra: &[&str], out: &std::path::Path) -> Output {
    let mut args = vec!["viewshed", "--dem", dem, "--x", x, "--y", y];
    args.extend_from_slice(extra);
    args.extend(["--out", out.to_str().expect("utf-8")]);
    run(&args)
}

fn small() -> String {
    example_scenario("small.toml").to_str().expect("utf-8 path").to_string()
}

/// Checks that `o` failed with exit code 1 and one error message that contains `wanted`, and
/// returns that message.
fn refused(o: &Output, wanted: &str, what: &str) -> String {
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "{what}: exit code; stderr: {stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "{what}: one error message, got {stderr}");
    assert!(stderr.contains(wanted), "{what}: expected {wanted:?} in {stderr}");
    for noise in ["Caused by", "Stack backtrace", "backtrace", "panicked", "Error: "] {
        assert!(!stderr.contains(noise), "{what}: {noise:?} in {stderr}");
    }
    assert!(o.stdout.is_empty(), "{what}: printed on stdout: {}", String::from_utf8_lossy(&o.stdout));
    errors[0].to_string()
}

#[test]
fn zero_counts_are_refused() {
    let s = small();
    let o = run(&["rank", "--scenario", &s, "--k", "0"]);
    refused(&o, "--k", "rank --k 0");
    let o = run(&["serve", "--scenario", &s, "--prefix", "never-started", "--top-k", "0"]);
    refused(&o, "--top-k", "serve --top-k 0");
    let dir = TempDir::new("cli-seeds");
    let out = dir.join("out");
    let o = run(&["demo", "--compare", "--seeds", "0", "--out", out.to_str().expect("utf-8")]);
    let msg = refused(&o, "--seeds", "demo --seeds 0");
    assert!(msg.contains("at least 1"), "{msg}");
    assert!(!out.exists(), "demo --seeds 0 created its output folder");
}

#[test]
fn a_missing_scenario_names_the_file_and_the_cause_once() {
    let o = run(&["rank", "--scenario", "/nonexistent/x.toml"]);
    let msg = refused(&o, "/nonexistent/x.toml", "rank, missing scenario");
    assert_eq!(msg.matches("No such file").count(), 1, "{msg}");
    assert_eq!(msg.matches("/nonexistent/x.toml").count(), 1, "{msg}");
    // the same for serve's scenario and viewshed's DEM
    let o = run(&["serve", "--scenario", "/nonexistent/x.toml", "--prefix", "never-started-missing"]);
    let msg = refused(&o, "/nonexistent/x.toml", "serve, missing scenario");
    assert_eq!(msg.matches("/nonexistent/x.toml").count(), 1, "{msg}");
    let dir = TempDir::new("cli-missing-dem");
    let out = dir.join("v.u8");
    let o = viewshed("/nonexistent/d.tif", ("1", "1"), &[], &out);
    let msg = refused(&o, "/nonexistent/d.tif", "viewshed, missing DEM");
    assert_eq!(msg.matches("/nonexistent/d.tif").count(), 1, "{msg}");
    assert!(!out.exists(), "viewshed wrote an output for a missing DEM");
}

#[test]
fn demo_checks_its_scenario_before_creating_the_output_folder() {
    let dir = TempDir::new("cli-demo-scenario");
    let bad = dir.join("typo.toml");
    let text = std::fs::read_to_string(example_scenario("demo_small.toml")).expect("example scenario");
    std::fs::write(&bad, text.replacen("[terrain]", "[terrain]\ndownsampel = 2", 1)).expect("write");
    for (scenario, wanted) in [
        (bad.to_str().expect("utf-8").to_string(), "downsampel"),
        ("/nonexistent/site.toml".to_string(), "/nonexistent/site.toml"),
    ] {
        let out = dir.join("out");
        let o = run(&["demo", "--in-process", "--scenario", &scenario, "--out", out.to_str().expect("utf-8")]);
        refused(&o, wanted, &format!("demo --scenario {scenario}"));
        assert!(!out.exists(), "demo created {} for a bad scenario", out.display());
    }
}

#[test]
fn an_unknown_key_in_a_scenario_is_named() {
    let dir = TempDir::new("cli-rank-typo");
    let bad = dir.join("typo.toml");
    let text = std::fs::read_to_string(example_scenario("small.toml")).expect("example scenario");
    std::fs::write(&bad, text.replacen("fov_deg", "fov_degs", 1)).expect("write");
    let o = run(&["rank", "--scenario", bad.to_str().expect("utf-8")]);
    refused(&o, "fov_degs", "rank, unknown key");
}

#[test]
fn a_negative_height_is_named_as_such() {
    let dir = TempDir::new("cli-viewshed-height");
    let dem = data("volcano_maungawhau_10m.f32");
    let out = dir.join("v.u8");
    let o = viewshed(dem.to_str().expect("utf-8"), ("275", "295"), &["--height", "-1"], &out);
    let msg = refused(&o, "--height", "viewshed --height -1");
    assert!(!msg.contains("cannot place the observer"), "{msg}");
    assert!(!out.exists());
}

#[test]
fn bad_values_of_enumerations_list_the_accepted_ones() {
    let s = small();
    let o = run(&["rank", "--scenario", &s, "--shed-mode", "bogus"]);
    refused(&o, "contribution, removal-loss", "rank --shed-mode bogus");
    let o = run(&["demo", "--pick", "best"]);
    refused(&o, "per-time, top, probabilistic, paper", "demo --pick best");
    let o = run(&["rank"]);
    refused(&o, "--scenario", "rank without a scenario");
    let o = run(&["no-such-command"]);
    refused(&o, "no-such-command", "an unknown command");
}

#[test]
fn help_texts_list_every_accepted_value() {
    for (args, values) in [
        (&["rank", "--help"][..], &["contribution", "removal-loss", "per-unit-cost", "at least 1"][..]),
        (&["demo", "--help"], &["per-time", "top", "probabilistic", "paper", "at least 1"]),
        (&["serve", "--help"], &["sleep", "spin", "spin-sleep", "at least 1"]),
        (&["--help"], &["--verbose", "--quiet", "version", "demo", "rank", "serve", "viewshed", "experiment"]),
    ] {
        let o = run(args);
        assert_eq!(o.status.code(), Some(0), "{args:?}");
        let help = String::from_utf8_lossy(&o.stdout);
        for v in values {
            assert!(help.contains(v), "{args:?}: {v:?} missing from\n{help}");
        }
    }
}

#[test]
fn version_prints_the_crate_and_wire_versions_on_stdout() {
    let o = run(&["version"]);
    assert_eq!(o.status.code(), Some(0));
    let out = String::from_utf8(o.stdout).expect("utf-8");
    assert!(out.contains(&format!("covrank {}", env!("CARGO_PKG_VERSION"))), "{out}");
    assert!(out.contains(&format!("wire contract {}", covrank_ipc_types::WIRE_VERSION)), "{out}");
    assert!(o.stderr.is_empty());
}

#[test]
fn rank_heads_its_lists_by_the_ranking_mode() {
    let s = small();
    let cases: [(&[&str], &str, &str); 3] = [
        (&[], "requested (highest c(o, P) first):", "pending (lowest c(o, E) first):"),
        (
            &["--shed-mode", "removal-loss"],
            "requested (highest c(o, P) first):",
            "pending (lowest removal loss score(P) - score(P without o) first):",
        ),
        (
            &["--rank-by", "per-unit-cost"],
            "requested (highest c(o, P) / cost first; shown: c(o, P)):",
            "pending (lowest c(o, E) / cost first; shown: c(o, E)):",
        ),
    ];
    for (extra, requested, pending) in cases {
        let mut args = vec!["rank", "--scenario", &s];
        args.extend(extra);
        let o = run(&args);
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        let text = String::from_utf8(o.stdout).expect("utf-8");
        assert!(text.contains(requested) && text.contains(pending), "{args:?}:\n{text}");
    }
}

#[test]
fn logging_follows_the_flags_and_rust_log() {
    let s = small();
    // the synthetic terrain is announced at info: hidden by default, shown by -v and RUST_LOG
    let info = "generating synthetic terrain";
    let stderr = |o: &Output| String::from_utf8_lossy(&o.stderr).into_owned();
    let o = run(&["rank", "--scenario", &s]);
    assert!(o.status.success() && !stderr(&o).contains(info), "{}", stderr(&o));
    let o = run(&["-v", "rank", "--scenario", &s]);
    assert!(o.status.success() && stderr(&o).contains(info), "{}", stderr(&o));
    let o = run(&["rank", "--scenario", &s, "-v"]);
    assert!(o.status.success() && stderr(&o).contains(info), "the flag is global: {}", stderr(&o));
    let o = covrank_command().args(["-q", "rank", "--scenario", &s]).env("RUST_LOG", "info").output().expect("runs");
    assert!(o.status.success() && stderr(&o).contains(info), "RUST_LOG wins over -q: {}", stderr(&o));
    let o = covrank_command().args(["rank", "--scenario", &s]).env("RUST_LOG", "=bad[").output().expect("runs");
    refused(&o, "RUST_LOG", "a bad RUST_LOG");
}

/// Runs covrank with its stdout a pipe whose reading end is already closed.
fn with_closed_stdout(args: &[&str]) -> Output {
    let (reader, writer) = std::io::pipe().expect("a pipe");
    drop(reader);
    covrank_command()
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .env_remove("RUST_LOG")
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .expect("covrank runs")
}

#[test]
fn a_closed_stdout_ends_quietly() {
    let s = small();
    let dir = TempDir::new("cli-closed-stdout");
    let out = dir.join("demo");
    for args in [
        vec!["rank", "--scenario", &s],
        vec!["rank", "--scenario", &s, "--json"],
        vec!["version"],
        vec!["demo", "--quick", "--in-process", "--out", out.to_str().expect("utf-8")],
    ] {
        let o = with_closed_stdout(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {stderr}");
        assert!(stderr.is_empty(), "{args:?} printed {stderr}");
    }
}
