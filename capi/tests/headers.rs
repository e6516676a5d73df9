//! The checked-in headers are the generated ones: `component/include/covrank.h` (cbindgen over
//! this crate) and `host_example/c/wire_layout.h` (Rust's sizes, alignments and offsets of every
//! wire type, which `host_example/c/layout_check.c` asserts against the C compiler's).
//!
//! `COVRANK_BLESS=1 cargo test -p covrank-capi --test headers` rewrites both.

use std::path::PathBuf;

use covrank_ipc_types::*;

#[path = "../../ipc_types/tests/wire_types/mod.rs"]
mod wire_types;

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bless() -> bool {
    std::env::var_os("COVRANK_BLESS").is_some_and(|v| v == "1")
}

fn check(relative: &str, fresh: &str) {
    let path = crate_dir().join("..").join(relative);
    if bless() {
        std::fs::write(&path, fresh).expect("write the header");
    }
    let current = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        current == fresh,
        "{relative} is stale: regenerate with COVRANK_BLESS=1 cargo test -p covrank-capi --test headers"
    );
    assert!(fresh.contains("DO NOT EDIT"));
}

#[test]
fn covrank_h_is_current() {
    let dir = crate_dir();
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml parses");
    let bindings = cbindgen::Builder::new()
        .with_crate(&dir)
        .with_config(config)
        .generate()
        .expect("cbindgen generates the header");
    let mut out = Vec::new();
    bindings.write(&mut out);
    let fresh = String::from_utf8(out).expect("the header is UTF-8");
    assert!(fresh.contains("#include \"covrank_ipc.h\""));
    for f in
        ["covrank_client_connect", "covrank_client_loan_grid", "covrank_coverage_acquire", "covrank_result_message"]
    {
        assert!(fresh.contains(f), "{f} missing from covrank.h");
    }
    check("component/include/covrank.h", &fresh);
}

/// (C type, Rust size, Rust alignment, [(field, offset)]) of a wire type.
type Layout = (&'static str, usize, usize, Vec<(&'static str, usize)>);

/// The layout of every wire type.
fn layouts() -> Vec<Layout> {
    use core::mem::{align_of, offset_of, size_of};
    let mut v: Vec<Layout> = Vec::new();
    macro_rules! ty {
        ($rust:ty, $c:literal, [$($field:ident),* $(,)?]) => {
            v.push(($c, size_of::<$rust>(), align_of::<$rust>(), vec![$((stringify!($field), offset_of!($rust, $field))),*]))
        };
    }
    wire_types::for_each_wire_type!(ty);
    v
}

/// The fields of every `typedef struct NAME { ... } NAME;` in a cbindgen header.
fn header_fields(header: &str) -> Vec<(String, Vec<String>)> {
    let mut out = Vec::new();
    let mut current: Option<Vec<String>> = None;
    for line in header.lines().map(str::trim) {
        if line == "typedef struct {" {
            current = Some(Vec::new());
        } else if let Some(fields) = current.as_mut() {
            if let Some(name) = line.strip_prefix("} ").and_then(|l| l.strip_suffix(';')) {
                out.push((name.to_owned(), current.take().unwrap_or_default()));
            } else if let Some(decl) = line.strip_suffix(';').filter(|l| !l.starts_with("//")) {
                let name =
                    decl.rsplit(' ').next().unwrap_or("").split('[').next().unwrap_or("").trim_start_matches('*');
                fields.push(name.to_owned());
            }
        }
    }
    out
}

#[test]
fn wire_layout_h_is_current_and_complete() {
    let layouts = layouts();
    // every struct of the wire header, with every field, is listed
    let ipc = std::fs::read_to_string(crate_dir().join("../ipc_types/include/covrank_ipc.h")).expect("covrank_ipc.h");
    let structs = header_fields(&ipc);
    assert_eq!(structs.len(), layouts.len(), "wire structs in covrank_ipc.h: {structs:?}");
    for (name, fields) in &structs {
        let l = layouts.iter().find(|l| l.0 == name).unwrap_or_else(|| panic!("{name} is not in layouts()"));
        let listed: Vec<&str> = l.3.iter().map(|f| f.0).collect();
        assert_eq!(&listed, fields, "fields of {name}");
    }
    let mut s = String::from(
        "/* Rust's layout of every wire type (size, alignment, field offsets), generated from\n \
         * core::mem::{size_of, align_of, offset_of} by capi/tests/headers.rs. DO NOT EDIT.\n \
         * Regenerate with: COVRANK_BLESS=1 cargo test -p covrank-capi --test headers\n \
         *\n \
         * One line per type: COVRANK_TYPE(type, rust_size, rust_align), then COVRANK_FIELD(type,\n \
         * field, rust_offset) for each field. Define both before including it. */\n",
    );
    for (c, size, align, fields) in &layouts {
        s.push_str(&format!("COVRANK_TYPE({c}, {size}, {align})"));
        for (f, off) in fields {
            s.push_str(&format!(" COVRANK_FIELD({c}, {f}, {off})"));
        }
        s.push('\n');
    }
    check("host_example/c/wire_layout.h", &s);
}
