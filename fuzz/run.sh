#!/usr/bin/env bash
# Builds and runs the pipeline fuzz target for DURATION_SECONDS (default 60) on one core.
#
#   fuzz/run.sh 900            # 15 minutes
#   FUZZ_TARGET_DIR=/tmp/x fuzz/run.sh 60
#
# Needs cargo-fuzz (`cargo install cargo-fuzz`). Stable Rust works: RUSTC_BOOTSTRAP=1 lets it
# take the -Z flags cargo-fuzz passes. The build is optimised with debug assertions and
# overflow checks, without a sanitizer (the pipeline is safe Rust; ASan would only slow it).
# The working corpus grows in fuzz/corpus/pipeline (seeded from fuzz/seeds/pipeline, which
# scripts/extract_seeds.sh rebuilds); crashes land in fuzz/artifacts/pipeline. A summary line
# (executions, coverage, crashes) is printed at the end and the full log kept in
# fuzz/logs/. Not run in CI.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"
duration="${1:-60}"
target_dir="${FUZZ_TARGET_DIR:-/tmp/fuzz-target}"
export RUSTC_BOOTSTRAP=1

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "cargo-fuzz is missing: cargo install cargo-fuzz" >&2
    exit 2
fi
if [ ! -d seeds/pipeline ] || [ -z "$(ls -A seeds/pipeline)" ]; then
    ./scripts/extract_seeds.sh
fi
mkdir -p corpus/pipeline artifacts/pipeline logs

build=(-O -a -s none --target-dir "$target_dir")
cargo fuzz build "${build[@]}" pipeline

log="logs/pipeline-$(date -u +%Y%m%dT%H%M%SZ).log"
before=$(ls artifacts/pipeline | wc -l)
set +e
# -timeout: a single input taking longer than 20 s is reported as a hang (a crash).
# -rss_limit_mb: a runaway allocation is reported too.
cargo fuzz run "${build[@]}" pipeline corpus/pipeline seeds/pipeline -- \
    -max_total_time="$duration" -max_len=8192 -timeout=20 -rss_limit_mb=3072 \
    -dict=pipeline.dict -print_final_stats=1 -print_pcs=0 \
    -artifact_prefix=artifacts/pipeline/ 2>&1 | tee "$log" | grep -E '^#[0-9]+.*(pulse|DONE|NEW)|ERROR|panicked|deadly|SUMMARY' | tail -n 40
status=${PIPESTATUS[0]}
set -e
after=$(ls artifacts/pipeline | wc -l)
execs=$(grep -oE 'stat::number_of_executed_units: *[0-9]+' "$log" | grep -oE '[0-9]+$' || true)
last=$(grep -E '^#[0-9]+' "$log" | tail -n 1 || true)
echo "summary: ${duration}s, executions ${execs:-?}, last status: ${last:-none}"
echo "summary: corpus $(ls corpus/pipeline | wc -l) files, new artifacts $((after - before)) (in fuzz/artifacts/pipeline), log $log, exit $status"
exit "$status"
