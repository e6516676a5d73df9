//! Unit tests of the wire contract: field names, typed codes, instance names, type names, the
//! descriptor's look-ups and byte round trips.

use super::*;
use zerocopy::{FromBytes, IntoBytes};

#[test]
fn field_names_round_trip_through_answers() {
    for (name, code) in FIELD_NAMES {
        assert_eq!(field_code(name), code);
        let mut a = Answer::default();
        a.set_field(name);
        assert_eq!(a.field, code);
        assert_eq!(a.field_name_str(), name);
    }
    let mut a = Answer::default();
    a.set_field("a_very_long_field_name_indeed");
    assert_eq!(a.field, FIELD_OTHER);
    assert_eq!(a.field_name_str(), "a_very_long_fiel");
}

#[test]
fn typed_codes_round_trip_and_refuse_unknown_integers() {
    for k in EventKind::ALL {
        assert_eq!(EventKind::try_from(k.code()), Ok(*k));
    }
    for k in ErrorCode::ALL {
        assert_eq!(ErrorCode::try_from(k.code()), Ok(*k));
    }
    for k in RequestKind::ALL {
        assert_eq!(RequestKind::try_from(k.code()), Ok(*k));
    }
    for s in WireState::ALL {
        assert_eq!(WireState::try_from(s.code()), Ok(*s));
    }
    assert_eq!(GridKind::try_from(GRID_PRIORITY), Ok(GridKind::Priority));
    assert_eq!(GridScope::try_from(GRID_FULL), Ok(GridScope::Full));
    assert_eq!(Matrix::try_from(MATRIX_PENDING), Ok(Matrix::Pending));
    assert_eq!(EventKind::try_from(42), Err(UnknownCode { what: "event kind", code: 42 }));
    assert_eq!(WireState::try_from(9).map_err(|e| e.to_string()), Err("unknown state 9".to_owned()));
    assert_eq!(ErrorCode::Claimed.name(), "claimed");
    // each variant's constant is the one its discriminant names
    let constants: Vec<(&str, u32)> = EventKind::CONSTANTS.iter().map(|c| (c.name, c.code)).collect();
    let variants: Vec<u32> = EventKind::ALL.iter().map(|k| u32::from(k.code())).collect();
    assert_eq!(constants.iter().map(|c| c.1).collect::<Vec<_>>(), variants);
    assert_eq!(constants[0], ("EVENT_ADD", u32::from(EVENT_ADD)));
    assert_eq!(ErrorCode::CONSTANTS.len(), ErrorCode::ALL.len());
    assert_eq!(WireState::CONSTANTS[3].name, "STATE_EXECUTED");
    // names are unique
    let mut names: Vec<&str> = ErrorCode::ALL.iter().map(|c| c.name()).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), ErrorCode::ALL.len());
}

#[test]
fn instance_names_are_checked() {
    let n = ServiceNames::new("rover-1_a").expect("valid");
    assert_eq!(n.events, "covrank/rover-1_a/events");
    assert_eq!(n.global_prefix, "covrank_rover-1_a_");
    assert_eq!(ServiceNames::new(""), Err(InstanceNameError::BadLength(0)));
    assert_eq!(ServiceNames::new("a/b"), Err(InstanceNameError::BadCharacter('/')));
    assert!(ServiceNames::new(&"x".repeat(65)).is_err());
}

#[test]
fn type_names_are_stable() {
    // SAFETY: `type_name` is only unsafe to implement; calling it reads a static string.
    let names = unsafe {
        [
            <ObservationEvent as ZeroCopySend>::type_name(),
            <GridHeader as ZeroCopySend>::type_name(),
            <Request as ZeroCopySend>::type_name(),
            <Answer as ZeroCopySend>::type_name(),
            <RankEntry as ZeroCopySend>::type_name(),
            <RankingHeader as ZeroCopySend>::type_name(),
            <CoverageHeader as ZeroCopySend>::type_name(),
            <Descriptor as ZeroCopySend>::type_name(),
        ]
    };
    assert_eq!(names, TYPE_NAMES.map(|(_, n)| n));
    // the version is in every name (the attributes are literals: this keeps them in step)
    let prefix = format!("covrank::v{WIRE_VERSION}::");
    for name in names {
        assert!(name.starts_with(&prefix), "{name} lacks {prefix}");
    }
}

#[test]
fn descriptor_looks_instruments_up_by_name() {
    let mut d = Descriptor { instrument_count: 2, ..Default::default() };
    assert!(d.instruments[0].set_name("navcam"));
    d.instruments[1].set_name("pancam");
    d.instruments[1].index = 1;
    assert_eq!(d.instrument_index("pancam"), Some(1));
    assert_eq!(d.instrument_index("navcam"), Some(0));
    assert_eq!(d.instrument_index("hazcam"), None);
    assert!(!d.instruments[0].set_name(&"n".repeat(INSTRUMENT_NAME_LEN)));
    assert_eq!(d.instruments[0].name_str(), "navcam");
    d.instrument_count = 1000;
    assert_eq!(d.instruments().len(), MAX_INSTRUMENTS);
    d.set_crate_version("0.1.0");
    assert_eq!(d.crate_version_str(), "0.1.0");
}

#[test]
fn bytes_round_trip() {
    let e = ObservationEvent {
        sequence: 7,
        host: 11,
        x: 1.5,
        y: -2.0,
        azimuth_deg: 90.0,
        cost: 1.0,
        id: 3,
        kind: 1,
        instrument: 2,
    };
    let bytes = e.as_bytes();
    assert_eq!(bytes.len(), 56);
    let back = ObservationEvent::read_from_bytes(bytes).expect("56 bytes");
    assert_eq!(back, e);
}

#[test]
fn a_ranking_carries_its_windows_after_the_entries() {
    // 2 entries, then E's 2 x 3 window (6 values, one element) and P's 1 x 7 (7 values, two)
    let mut header = RankingHeader { n_requested: 1, n_pending: 1, ..Default::default() };
    header.flags = RANKING_FLAG_WINDOW_EXECUTED | RANKING_FLAG_WINDOW_PENDING;
    header.windows[0] = CoverageWindow { base_version: 4, version: 5, rows: 2, cols: 3, ..Default::default() };
    header.windows[1] = CoverageWindow { rows: 1, cols: 7, value_offset: 6, ..Default::default() };
    assert_eq!(window_entries(6) + window_entries(7), 3);
    let mut slice = vec![RankEntry::default(); 2 + window_entries(13)];
    slice[0].id = 17;
    window_values_mut(&header, &mut slice, Matrix::Executed).expect("room").copy_from_slice(&[1.0; 6]);
    let p = window_values_mut(&header, &mut slice, Matrix::Pending).expect("room");
    for (k, v) in p.iter_mut().enumerate() {
        *v = k as f32;
    }
    assert_eq!(slice[0].id, 17, "the entries stay");
    assert_eq!(window_values(&header, &slice, Matrix::Executed), Some(&[1.0f32; 6][..]));
    assert_eq!(window_values(&header, &slice, Matrix::Pending), Some(&[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0][..]));
    assert_eq!(header.window(Matrix::Executed).map(|w| (w.base_version, w.version)), Some((4, 5)));
    // a slice too short, or no flag: no values
    assert_eq!(window_values(&header, &slice[..4], Matrix::Pending), None);
    header.flags = RANKING_FLAG_WINDOW_PENDING;
    assert_eq!(window_values(&header, &slice, Matrix::Executed), None);
    assert!(header.window(Matrix::Executed).is_none());
}
