//! Every generated C file compiles cleanly with strict warnings, as C99, with gcc (and clang
//! when it is installed), in both precisions, and the header also compiles as C++ if g++ is
//! installed (the `extern "C"` guard).

mod common;

use common::models;
use gearforge::codegen::backend::C;
use std::process::Command;

const WARNINGS: &[&str] = &[
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Wpedantic",
    "-Wconversion",
    "-Wdouble-promotion",
    "-Wshadow",
    "-Werror",
];

fn have(tool: &str) -> bool {
    Command::new(tool)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn generated_c_compiles_without_warnings() {
    let mut compilers = vec!["gcc"];
    if have("clang") {
        compilers.push("clang");
    }
    assert!(have("gcc"), "gcc is needed for the C tests");
    for l in models() {
        for &p in common::precisions(&l.design) {
            let dir = tempfile::tempdir().expect("temp dir");
            for f in l.generate(&C, p) {
                std::fs::write(dir.path().join(&f.name), &f.contents).expect("write");
            }
            // A user of the header, to compile the header on its own too.
            let user = format!(
                "#include \"{0}.h\"\nint {0}_user(void);\nint {0}_user(void) {{ {0}_state st; {0}_init(&st); return (int){0}_faults(&st) + {1}_ORDER + {1}_ESTIMATES; }}\n",
                l.name(),
                l.name().to_ascii_uppercase()
            );
            std::fs::write(dir.path().join("user.c"), user).expect("write");
            for cc in &compilers {
                for src in [format!("{}.c", l.name()), "user.c".to_owned()] {
                    for opt in ["-O0", "-O2"] {
                        let out = Command::new(cc)
                            .args(WARNINGS)
                            .arg(opt)
                            .args(["-c", &src, "-o", "/dev/null"])
                            .current_dir(dir.path())
                            .output()
                            .expect("run the compiler");
                        assert!(
                            out.status.success(),
                            "{cc} {opt} {} ({}):\n{}",
                            src,
                            p.name(),
                            String::from_utf8_lossy(&out.stderr)
                        );
                    }
                }
            }
            if have("g++") {
                let out = Command::new("g++")
                    .args(["-x", "c++", "-std=c++11", "-Wall", "-Wextra", "-Werror"])
                    .args(["-c", "user.c", "-o", "/dev/null"])
                    .current_dir(dir.path())
                    .output()
                    .expect("run g++");
                assert!(
                    out.status.success(),
                    "g++ {}: {}",
                    l.name(),
                    String::from_utf8_lossy(&out.stderr)
                );
            }
        }
    }
}

#[test]
fn f32_code_uses_no_double() {
    let f32 = gearforge::codegen::Precision::F32;
    for l in models()
        .iter()
        .filter(|l| common::precisions(&l.design).contains(&f32))
    {
        for f in l.generate(&C, f32) {
            let body: String = f
                .contents
                .lines()
                .filter(|l| !l.trim_start().starts_with("/*") && !l.trim_start().starts_with('*'))
                .collect::<Vec<_>>()
                .join("\n");
            assert!(!body.contains("double"), "{}", f.name);
            assert!(!body.contains("tanh("), "{}: f32 uses tanhf", f.name);
        }
    }
}
