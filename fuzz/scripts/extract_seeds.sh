#!/usr/bin/env bash
# Builds the seed corpus of the pipeline fuzz target in fuzz/seeds/pipeline/:
#   - every models/*.yaml,
#   - the three valid bases and every row of the bad-model table in core/tests/model_bad.rs.
# The table is Rust (rows are edits of the bases), so it is evaluated, not parsed: the file,
# minus its proptests, is compiled into a throwaway binary next to a `main` that writes each
# row's YAML to a file. Idempotent; file names are stable (model name / row number + slug).
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
root="$(cd "$here/.." && pwd)"
out="$here/seeds/pipeline"
mkdir -p "$out"
rm -f "$out"/*.yaml

for f in "$root"/models/*.yaml; do
    cp "$f" "$out/model_$(basename "$f")"
done

work="$(mktemp -d /tmp/gearforge-seeds.XXXXXX)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/src"
cat > "$work/Cargo.toml" <<TOML
[package]
name = "gearforge-seed-extract"
version = "0.0.0"
edition = "2024"
publish = false
[dependencies]
gearforge-core = { path = "$root/core" }
[workspace]
TOML
# Drop the inner doc comments and attribute, the proptest import and the proptest block (the file's tail).
sed -e '\#^//!#d' -e '/^#!\[/d' -e '/^use proptest::/d' -e '/^proptest! {/,$d' \
    "$root/core/tests/model_bad.rs" > "$work/src/table.rs"
cat > "$work/src/main.rs" <<'RS'
#![allow(dead_code, unused_imports)]
include!("table.rs");
fn main() {
    let out = std::path::PathBuf::from(std::env::args().nth(1).expect("output folder"));
    let slug = |s: &str| -> String {
        s.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '_' }).collect()
    };
    for (name, base) in [("nf", NF), ("train", TRAIN), ("eq", EQ)] {
        std::fs::write(out.join(format!("base_{name}.yaml")), base).expect("write");
    }
    let rows = rows();
    for (i, r) in rows.iter().enumerate() {
        let f = out.join(format!("bad_{i:02}_{}.yaml", slug(r.what)));
        std::fs::write(f, &r.yaml).expect("write");
    }
    println!("{} bad-model rows", rows.len());
}
RS
CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/tmp/fuzz-target}/seed-extract" \
    cargo run --quiet --manifest-path "$work/Cargo.toml" -- "$out"
echo "$(ls "$out" | wc -l) seed files in $out"
