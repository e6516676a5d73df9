//! The checked-in C header is the generated one, and C sees the same layout as Rust.
//!
//! `COVRANK_BLESS=1 cargo test -p covrank-ipc-types --test c_header` rewrites the header.

use std::path::{Path, PathBuf};
use std::process::Command;

use covrank_ipc_types::*;

mod wire_types;

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every typed code's constants, in the order of the codes.
const CODES: [&[CodeConstant]; 7] = [
    EventKind::CONSTANTS,
    GridKind::CONSTANTS,
    GridScope::CONSTANTS,
    RequestKind::CONSTANTS,
    ErrorCode::CONSTANTS,
    WireState::CONSTANTS,
    Matrix::CONSTANTS,
];

/// The code constants as plain Rust items: `wire_code!` declares them, and cbindgen does not
/// expand macros, so it reads them from this file.
fn code_constants_source() -> String {
    let mut s = String::new();
    for c in CODES.iter().flat_map(|code| code.iter()) {
        for line in c.doc {
            s.push_str(&format!("///{line}\n"));
        }
        s.push_str(&format!("pub const {}: u32 = {};\n\n", c.name, c.code));
    }
    s
}

fn generate() -> String {
    let dir = crate_dir();
    let codes = std::env::temp_dir().join(format!("covrank_codes_{}.rs", std::process::id()));
    std::fs::write(&codes, code_constants_source()).expect("write the code constants");
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml parses");
    let bindings = cbindgen::Builder::new()
        .with_src(&codes)
        .with_crate(&dir)
        .with_config(config)
        .generate()
        .expect("cbindgen generates the header");
    let _ = std::fs::remove_file(&codes);
    let mut out = Vec::new();
    bindings.write(&mut out);
    String::from_utf8(out).expect("the header is UTF-8")
}

#[test]
fn checked_in_header_is_current() {
    let path = crate_dir().join("include/covrank_ipc.h");
    let fresh = generate();
    if std::env::var_os("COVRANK_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&path, &fresh).expect("write the header");
    }
    let current = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        current == fresh,
        "{} is stale: regenerate with COVRANK_BLESS=1 cargo test -p covrank-ipc-types --test c_header",
        path.display()
    );
    assert!(fresh.contains("DO NOT EDIT"));
}

/// `[("COVRANK_X", X), ...]`: the C names of constants (the header's prefix) with their Rust
/// values (`as T` first: each value cast to `T`).
macro_rules! c_names {
    (as $t:ty: $($name:ident),* $(,)?) => {
        [$((concat!("COVRANK_", stringify!($name)), $name as $t)),*]
    };
    ($($name:ident),* $(,)?) => {
        [$((concat!("COVRANK_", stringify!($name)), $name)),*]
    };
}

/// (C expression, Rust value) pairs the C program prints and the test compares.
fn layout_facts() -> Vec<(String, usize)> {
    use core::mem::{align_of, offset_of, size_of};
    let mut v: Vec<(String, usize)> = Vec::new();
    macro_rules! ty {
        ($rust:ty, $c:literal, [$($field:ident),* $(,)?]) => {
            v.push((format!("sizeof({})", $c), size_of::<$rust>()));
            v.push((format!("_Alignof({})", $c), align_of::<$rust>()));
            $( v.push((format!("offsetof({}, {})", $c, stringify!($field)), offset_of!($rust, $field))); )*
        };
    }
    wire_types::for_each_wire_type!(ty);
    for (name, value) in c_names!(
        as usize:
        EVENT_ADD,
        EVENT_WITHDRAW,
        GRID_PRIORITY,
        GRID_PATCH,
        REQUEST_RESYNC,
        ERR_UNKNOWN_GROUND,
        ERR_BAD_SLICE_LENGTH,
        FIELD_CELL_SIZE,
        FIELD_NAME_LEN,
        RANKING_FLAG_HAS_SHED,
        RANKING_FLAG_ANSWER,
        RANKING_FLAG_WINDOW_EXECUTED,
        RANKING_FLAG_WINDOW_PENDING,
        VALUES_PER_ENTRY,
        NO_ID,
        WIRE_VERSION,
        REQUEST_CLAIM,
        ERR_CLAIMED,
        ERR_NOT_CONTROLLER,
        COVERAGE_FLAG_FULL,
        MAX_INSTRUMENTS,
        MAX_KNOTS
    ) {
        v.push((name.to_owned(), value));
    }
    v
}

/// (C macro, Rust string) pairs: the iceoryx2 type names and the service-name parts, which
/// cbindgen cannot export.
fn type_names() -> [(&'static str, &'static str); 23] {
    c_names!(
        TYPE_NAME_OBSERVATION_EVENT,
        TYPE_NAME_GRID_HEADER,
        TYPE_NAME_REQUEST,
        TYPE_NAME_ANSWER,
        TYPE_NAME_RANK_ENTRY,
        TYPE_NAME_RANKING_HEADER,
        TYPE_NAME_COVERAGE_HEADER,
        TYPE_NAME_DESCRIPTOR,
        TYPE_NAME_F32,
        SERVICE_ROOT,
        GLOBAL_PREFIX_HEAD,
        GLOBAL_PREFIX_TAIL,
        SERVICE_DESCRIPTOR,
        SERVICE_EVENTS,
        SERVICE_GRIDS,
        SERVICE_REQUESTS,
        SERVICE_ANSWERS,
        SERVICE_RANKINGS,
        SERVICE_EXECUTED,
        SERVICE_PENDING,
        SERVICE_WAKE_SERVICE,
        SERVICE_WAKE_HOST,
        SERVICE_ROOT
    )
}

fn c_program(header_dir: &Path, facts: &[(String, usize)]) -> String {
    let mut s = format!(
        "#include <stddef.h>\n#include <stdio.h>\n#include \"{}/covrank_ipc.h\"\nint main(void) {{\n",
        header_dir.display()
    );
    for (expr, _) in facts {
        s.push_str(&format!("    printf(\"%zu\\n\", (size_t)({expr}));\n"));
    }
    for (name, _) in type_names() {
        s.push_str(&format!("    printf(\"%s\\n\", {name});\n"));
    }
    s.push_str("    return 0;\n}\n");
    s
}

#[test]
fn c_sees_the_rust_layout() {
    let facts = layout_facts();
    let tmp = std::env::temp_dir().join(format!("covrank_c_layout_{}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("temp dir");
    let src = tmp.join("layout.c");
    let exe = tmp.join("layout");
    std::fs::write(&src, c_program(&crate_dir().join("include"), &facts)).expect("write C file");
    let cc = std::env::var("CC").unwrap_or_else(|_| "gcc".to_owned());
    let status = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-o"])
        .arg(&exe)
        .arg(&src)
        .status()
        .expect("run the C compiler");
    assert!(status.success(), "{cc} failed on the generated header");
    let out = Command::new(&exe).output().expect("run the C program");
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).expect("UTF-8");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), facts.len() + type_names().len());
    let c_values: Vec<usize> = lines[..facts.len()].iter().map(|l| l.parse().expect("a number")).collect();
    for ((expr, rust), c) in facts.iter().zip(&c_values) {
        assert_eq!(*rust, *c, "{expr}: Rust says {rust}, C says {c}");
    }
    for ((name, rust), c) in type_names().iter().zip(&lines[facts.len()..]) {
        assert_eq!(rust, c, "{name}: Rust says {rust}, C says {c}");
    }
    let _ = std::fs::remove_dir_all(&tmp);
}
