//! Gives the shared library its soname (`libcovrank.so`), so hosts record that name rather
//! than the path they were linked against.
fn main() {
    if std::env::var("CARGO_CFG_TARGET_OS").is_ok_and(|os| os == "linux") {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libcovrank.so");
    }
}
