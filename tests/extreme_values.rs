//! Numbers at their extremes, through the wire and through the CLI.
//!
//! * **Wire**: observation adds with positions, azimuths and costs drawn from the extremes of
//!   f64 (±MAX, ±1e300, ±1e17, the smallest normal and subnormal values, ±0, ±inf, NaN) among
//!   ordinary values, and terrain and priority patches with f32 extremes, go to a live
//!   `covrank serve` and, decoded by the service's own edge, to an in-process engine built from
//!   the same scenario. Each answer must carry the code (and field) the in-process path gives —
//!   OK, or a refusal naming the field — and after the sweep the service's full ranking, scores
//!   and counts equal the engine's bit for bit, every contribution finite and never negative: an
//!   extreme value is either handled exactly as the engine defines it or refused, and nothing
//!   else happens.
//! * **CLI**: scenario files whose observations and instruments carry the same extremes go to
//!   `covrank rank` under `ulimit -v 4194304`: exit status 0 with finite scores, or 1 with one
//!   `error:` line; never a panic (status 101) or a signal.

use std::time::Duration;

use covrank_component::client::{ClientError, Observation};
use covrank_component::engine::{CoverageEngine, EngineConfig, Event, Scenario};
use covrank_component::service::adapter::{Rejection, wire_code};
use covrank_component::service::edge::{self, EdgeContext};
use covrank_ipc_types::{self as wire, GridKind, GridScope, Window};
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::TestRunner;

mod common;
use common::{ServiceProcess, T, TempDir};

/// f64 values at the edges of the representable, among a few ordinary ones.
fn extreme_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::MAX),
        Just(-f64::MAX),
        Just(1e300),
        Just(-1e300),
        Just(1e17),
        Just(-1e17),
        Just(f64::MIN_POSITIVE),
        Just(5e-324),
        Just(0.0),
        Just(-0.0),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::NAN),
        -1e6f64..1e6,
        0.0f64..48.0,
    ]
}

/// f32 values at the edges of the representable, among ordinary heights and priorities.
fn extreme_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::MAX),
        Just(-f32::MAX),
        Just(1e30f32),
        Just(-1e30f32),
        Just(f32::MIN_POSITIVE),
        Just(1e-45f32),
        Just(0.0f32),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(f32::NAN),
        -10.0f32..10.0,
        0.0f32..1.0,
    ]
}

#[derive(Debug, Clone)]
enum Probe {
    Add { x: f64, y: f64, azimuth: f64, cost: f64, instrument: u16 },
    Schedule,
    Patch { terrain: bool, row0: usize, col0: usize, rows: usize, cols: usize, values: Vec<f32> },
}

/// `base` with the fields picked by `mask` replaced by extremes.
fn with_extremes<const N: usize>(base: [f64; N], mask: u8, extremes: [f64; N]) -> [f64; N] {
    core::array::from_fn(|i| if mask & (1 << i) != 0 { extremes[i] } else { base[i] })
}

/// An ordinary value for each of `N` fields (drawn from `ranges`), one or two of them replaced
/// by an extreme.
fn mostly_ordinary<const N: usize>(ranges: [(f64, f64); N]) -> impl Strategy<Value = [f64; N]> {
    let base = ranges.map(|(lo, hi)| lo..hi);
    let picks = (0..N as u8, 0..N as u8, any::<bool>());
    (base, picks, [(); N].map(|()| extreme_f64())).prop_map(|(base, (a, b, two), extremes)| {
        let mask = (1u8 << a) | if two { 1u8 << b } else { 0 };
        with_extremes(base, mask, extremes)
    })
}

fn probe() -> impl Strategy<Value = Probe> {
    prop_oneof![
        4 => (mostly_ordinary([(0.0, 48.0), (0.0, 48.0), (0.0, 360.0), (0.5, 3.0)]), 0u16..3)
            .prop_map(|([x, y, azimuth, cost], instrument)| Probe::Add { x, y, azimuth, cost, instrument }),
        1 => Just(Probe::Schedule),
        2 => (any::<bool>(), 0usize..90, 0usize..90, 1usize..5, 1usize..5, proptest::collection::vec(extreme_f32(), 16))
            .prop_map(|(terrain, row0, col0, rows, cols, values)| Probe::Patch {
                terrain,
                row0,
                col0,
                rows,
                cols,
                values: values[..rows * cols].to_vec(),
            }),
    ]
}

fn engine() -> CoverageEngine {
    Scenario::load(&common::scenario()).expect("scenario").build(&EngineConfig::default()).expect("engine")
}

/// What the in-process path answers: the edge's refusal, the engine's, or OK.
fn expected(engine: &mut CoverageEngine, decoded: Result<Event, Rejection>) -> (u16, String) {
    match decoded {
        Err(r) => (r.code.code(), r.field.to_owned()),
        Ok(e) => match engine.apply(&e) {
            Ok(()) => (wire::OK, String::new()),
            Err(err) => (wire_code(err.kind()).code(), String::new()),
        },
    }
}

#[test]
fn extreme_magnitudes_through_the_wire_are_handled_as_the_engine_defines_or_refused() {
    common::pin_host();
    let svc = ServiceProcess::start("extremes", 8);
    let mut c = svc.client();
    let mut local = engine();
    let ctx = EdgeContext { geometry: *local.geometry(), instruments: local.instruments().len() };
    let mut next_id = 10_000u32;
    let mut added: Vec<u32> = Vec::new();
    let mut tally = [0usize; 2]; // applied, refused
    // 160 probes drawn from the strategy (seeded: the same sequence every run), sent in order
    let mut runner = TestRunner::deterministic();
    let probes = proptest::collection::vec(probe(), 160).new_tree(&mut runner).expect("probes").current();
    for (k, p) in probes.into_iter().enumerate() {
        let (seq, want) = match p.clone() {
            Probe::Add { x, y, azimuth, cost, instrument } => {
                next_id += 1;
                let id = next_id;
                let ev = wire::ObservationEvent {
                    kind: wire::EVENT_ADD,
                    id,
                    instrument,
                    x,
                    y,
                    azimuth_deg: azimuth,
                    cost,
                    ..Default::default()
                };
                let want = expected(&mut local, edge::decode_event(&ev, &ctx));
                if want.0 == wire::OK {
                    added.push(id);
                }
                let obs = Observation { id, instrument, x, y, azimuth_deg: azimuth, cost };
                (c.add(&obs), want)
            }
            Probe::Schedule => {
                let Some(id) = added.pop() else { continue };
                let ev = wire::ObservationEvent { kind: wire::EVENT_SCHEDULE, id, ..Default::default() };
                let want = expected(&mut local, edge::decode_event(&ev, &ctx));
                (c.schedule(id), want)
            }
            Probe::Patch { terrain, row0, col0, rows, cols, values } => {
                let kind = if terrain { GridKind::Terrain } else { GridKind::Priority };
                let header = wire::GridHeader {
                    kind: kind.code(),
                    scope: GridScope::Patch.code(),
                    row0: row0 as u32,
                    col0: col0 as u32,
                    rows: rows as u32,
                    cols: cols as u32,
                    ..Default::default()
                };
                let want = expected(&mut local, edge::decode_grid(&header, &values, &ctx));
                let w = Window { row0: row0 as u32, col0: col0 as u32, rows: rows as u32, cols: cols as u32 };
                (c.send_grid(kind, GridScope::Patch, w, &values), want)
            }
        };
        let seq = match seq {
            Ok(s) => s,
            // the client refuses what it can see is wrong before it sends; the in-process path
            // must refuse it too
            Err(ClientError::BadGrid { .. }) => {
                assert_ne!(want.0, wire::OK, "probe {k} {p:?}: the client refused what the service accepts");
                continue;
            }
            Err(e) => panic!("probe {k} {p:?}: send failed: {e}"),
        };
        let answer = c.wait_answer(seq, T).expect("answered");
        tally[usize::from(answer.code != wire::OK)] += 1;
        assert_eq!(answer.code, want.0, "probe {k} {p:?}: answer {answer:?}");
        if !want.1.is_empty() {
            assert_eq!(answer.field_name_str(), want.1.as_str(), "probe {k} {p:?}");
        }
    }
    eprintln!("extreme values through the wire: {} applied, {} refused", tally[0], tally[1]);
    assert!(tally[0] > 0 && tally[1] > 0, "the sweep both applies and refuses: {tally:?}");
    // the service's state is the engine's, bit for bit, and every number in it is sane
    let full = c.full_ranking(T).expect("full ranking");
    let theirs: Vec<_> =
        full.requested.iter().chain(&full.pending).map(|e| (e.id, e.state, e.contribution.to_bits())).collect();
    let ours: Vec<_> = local
        .requested_ranking()
        .chain(local.pending_ranking())
        .map(|e| (e.id, edge::wire_state(e.state), e.contribution.to_bits()))
        .collect();
    assert_eq!(theirs, ours, "rankings");
    assert_eq!(full.header.executed_score.to_bits(), local.executed_score().to_bits());
    assert_eq!(full.header.pending_score.to_bits(), local.pending_score().to_bits());
    for e in full.requested.iter().chain(&full.pending) {
        assert!(e.contribution.is_finite() && e.contribution >= 0.0, "{e:?}");
    }
    assert!(full.header.pending_score.is_finite() && full.header.executed_score.is_finite());
    // and it still serves an ordinary event
    let (a, _) = c.call(|c| c.schedule(5), Duration::from_secs(15)).expect("answered");
    assert!(a.code == wire::OK || a.error_code().is_ok(), "{a:?}");
}

/// One scenario file with an observation and an instrument at the given values.
fn scenario_text(x: f64, y: f64, azimuth: f64, cost: f64, mast: f64, r2: f64) -> String {
    let v = |f: f64| {
        if f.is_nan() {
            "nan".to_owned()
        } else if f.is_infinite() {
            if f > 0.0 { "inf".to_owned() } else { "-inf".to_owned() }
        } else {
            format!("{f:e}")
        }
    };
    format!(
        "[terrain]\ndem = \"synthetic:craters?seed=7&size=48&cell=0.5\"\n\n\
         [[instrument]]\nname = \"cam\"\nmast_height = {}\nfov_deg = 90.0\nr0 = 0.5\nr1 = 2.0\nq1 = 0.5\nr2 = {}\nq_spread = 0.2\n\n\
         [[observation]]\nid = 1\ninstrument = \"cam\"\nx = {}\ny = {}\nazimuth_deg = {}\ncost = {}\n\n\
         [[observation]]\nid = 2\ninstrument = \"cam\"\nx = 12.0\ny = 12.0\n",
        v(mast),
        v(r2),
        v(x),
        v(y),
        v(azimuth),
        v(cost)
    )
}

#[test]
fn extreme_magnitudes_through_the_cli_are_handled_or_one_clear_error() {
    let dir = TempDir::new("extremes-cli");
    let path = dir.join("s.toml");
    let mut runner = TestRunner::deterministic();
    // x, y, azimuth, cost, mast height, far range
    let values = mostly_ordinary([(1.0, 23.0), (1.0, 23.0), (0.0, 360.0), (0.5, 3.0), (0.5, 3.0), (3.0, 9.0)]);
    let mut tally = [0usize; 2]; // ranked, refused
    let cases = proptest::collection::vec(values, 48).new_tree(&mut runner).expect("cases").current();
    for (k, [x, y, azimuth, cost, mast, r2]) in cases.into_iter().enumerate() {
        let text = scenario_text(x, y, azimuth, cost, mast, r2);
        std::fs::write(&path, &text).expect("write");
        // under a 4 GiB address-space limit, as an onboard process would run
        let out = std::process::Command::new("sh")
            .args(["-c", "ulimit -v 4194304 && exec \"$0\" \"$@\"", env!("CARGO_BIN_EXE_covrank"), "rank", "--json"])
            .arg("--scenario")
            .arg(&path)
            .output()
            .expect("covrank runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        tally[usize::from(out.status.code() != Some(0))] += 1;
        match out.status.code() {
            Some(0) => {
                let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("rank --json prints JSON");
                for key in ["executed_score", "pending_score"] {
                    let s = json[key].as_f64();
                    assert!(s.is_some_and(f64::is_finite), "case {k}: {key} = {:?}\n{text}", json[key]);
                }
            }
            Some(1) => {
                let errors = stderr.lines().filter(|l| l.starts_with("error:")).count();
                assert_eq!(errors, 1, "case {k}: one error line: {stderr}\n{text}");
                assert!(!stderr.contains("panicked"), "case {k}: {stderr}");
            }
            other => panic!("case {k}: exit {other:?} (a panic or a signal): {stderr}\n{text}"),
        }
    }
    eprintln!("extreme values through the CLI: {} ranked, {} refused", tally[0], tally[1]);
    assert!(tally[0] > 0 && tally[1] > 0, "the sweep both ranks and refuses: {tally:?}");
}
