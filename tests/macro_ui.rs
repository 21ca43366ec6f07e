//! Compile-fail tests of `gearforge::controller!` (trybuild; the expected compiler output is
//! committed in tests/ui/*.stderr). Compiler output can change between Rust releases, and
//! trybuild builds gearforge once more in a target folder of its own, so these run only with
//! `GEARFORGE_TRYBUILD=1 cargo test --test macro_ui` (`TRYBUILD=overwrite` rewrites the .stderr
//! files: review them like code).

#[test]
fn controller_macro_compile_errors() {
    if std::env::var_os("GEARFORGE_TRYBUILD").is_none() {
        eprintln!("skipped: set GEARFORGE_TRYBUILD=1 to run the controller! compile-fail tests");
        return;
    }
    // trybuild compiles each case as a crate of its own under target/tests/trybuild, whose
    // CARGO_MANIFEST_DIR holds no models: point the macro at this package instead.
    // SAFETY: the only test of this binary sets it before trybuild starts any thread, and nothing
    // else in the process reads or writes the environment concurrently.
    #[allow(unsafe_code)]
    unsafe {
        std::env::set_var("GEARFORGE_MACRO_MANIFEST_DIR", env!("CARGO_MANIFEST_DIR"));
    }
    let t = trybuild::TestCases::new();
    t.compile_fail("tests/ui/*.rs");
}
