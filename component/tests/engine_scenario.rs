//! Scenario files: relative paths, real DEMs with downsampling and z-down heights, JSON, and
//! the shipped example.

use std::path::{Path, PathBuf};

use covrank_component::engine::{EngineConfig, ObsState, Scenario, ScenarioError};

/// A file of the real test DEMs: `$COVRANK_TEST_DATA`, or the workspace's `tests/data`.
fn shared(name: &str) -> PathBuf {
    match std::env::var_os("COVRANK_TEST_DATA") {
        Some(d) => PathBuf::from(d).join(name),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data").join(name),
    }
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("covrank-engine-scenario-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

#[test]
fn paths_are_relative_to_the_scenario_file_and_frames_apply() {
    let dir = temp_dir("rel");
    std::fs::create_dir_all(dir.join("dem")).expect("dir");
    for ext in ["f32", "json"] {
        std::fs::copy(shared(&format!("volcano_maungawhau_10m.{ext}")), dir.join(format!("dem/v.{ext}")))
            .expect("copy");
    }
    // The volcano is 87 x 61 cells of 10 m: downsampled by 2 it is 44 x 31 cells of 20 m (the
    // terrain module keeps partial edge blocks).
    let text = |frame: &str| {
        format!(
            "[terrain]\ndem = \"dem/v.f32\"\ndownsample = 2\nheight_frame = \"{frame}\"\n\
             [[instrument]]\nname = \"wide\"\nmast_height = 2.0\nr0 = 10.0\nr1 = 100.0\nq1 = 0.5\nr2 = 150.0\nq_spread = 0.2\n\
             [[observation]]\nid = 1\ninstrument = \"wide\"\nx = 300.0\ny = 400.0\nstate = \"executed\"\n"
        )
    };
    std::fs::write(dir.join("up.toml"), text("z_up")).expect("write");
    std::fs::write(dir.join("down.toml"), text("z_down")).expect("write");
    let up = Scenario::load(&dir.join("up.toml")).expect("loads").build(&EngineConfig::default()).expect("builds");
    let g = up.geometry();
    assert_eq!((g.rows, g.cols, g.cell_size), (44, 31, 20.0));
    assert!(up.terrain().data().iter().all(|v| *v > 90.0), "heights z-up");
    assert_eq!(up.state(1), Some(ObsState::Executed));
    assert!(up.executed_score() > 0.0);
    let down = Scenario::load(&dir.join("down.toml")).expect("loads").build(&EngineConfig::default()).expect("builds");
    assert!(down.terrain().data().iter().all(|v| *v < -90.0), "z-down heights are negated");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn json_scenarios_and_default_instruments() {
    let dir = temp_dir("json");
    let json = r#"{
        "terrain": { "dem": "synthetic:craters?seed=2&size=64&cell=0.5" },
        "priority": { "default": 0.5 },
        "observation": [
            { "id": 7, "instrument": "navcam", "x": 16.0, "y": 16.0, "state": "pending", "energy_wh": 3.0 },
            { "id": 8, "instrument": "pancam", "x": 10.0, "y": 10.0, "azimuth_deg": 45.0, "cost": 2.0 }
        ],
        "mission": { "battery_wh": 500.0 }
    }"#;
    let p = dir.join("s.json");
    std::fs::write(&p, json).expect("write");
    let s = Scenario::load(&p).expect("loads");
    assert_eq!(s.mission.as_ref().map(|m| (m.battery_wh, m.drive_power_w)), Some((500.0, 100.0)));
    let e = s.build(&EngineConfig::default()).expect("builds");
    assert!(e.instrument_id("navcam").is_some() && e.instrument_id("microscopic_imager").is_some());
    assert!(e.priority().data().iter().all(|v| *v == 0.5));
    assert_eq!(e.state(7), Some(ObsState::Pending));
    assert_eq!(e.observation(8).map(|o| o.cost), Some(2.0));
    std::fs::write(dir.join("s.yaml"), json).expect("write");
    assert!(matches!(Scenario::load(&dir.join("s.yaml")), Err(ScenarioError::UnsupportedExtension(_))));
    std::fs::write(&p, json.replace("\"cost\"", "\"costs\"")).expect("write");
    assert!(matches!(Scenario::load(&p), Err(ScenarioError::Parse { .. })), "unknown keys are errors");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_shipped_example_builds() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/scenarios/small.toml");
    let e = Scenario::load(&p).expect("loads").build(&EngineConfig::default()).expect("builds");
    let c = e.counts();
    assert_eq!((c.requested, c.pending, c.committed, c.executed), (4, 2, 1, 1));
}
