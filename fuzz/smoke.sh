#!/usr/bin/env bash
# Fuzz smoke test: builds the seed corpora, replays the regression inputs,
# then runs each fuzz target for FUZZ_SECONDS (default 30) seconds. Exits
# non-zero on the first crash (the input is left in fuzz/artifacts/<target>/).
#
#     fuzz/smoke.sh                     # from anywhere; ~1 min per target plus builds
#     FUZZ_SECONDS=1800 fuzz/smoke.sh   # the long runs of fuzz/README.md
#
# Needs the nightly toolchain (rustup) for cargo-fuzz; installs cargo-fuzz
# from crates.io when it is missing.
set -euo pipefail
cd "$(dirname "$0")"

secs=${FUZZ_SECONDS:-30}
targets=${FUZZ_TARGETS:-"from_blob rollout"}

if ! cargo +nightly --version >/dev/null 2>&1; then
    echo "error: fuzz/smoke.sh needs the nightly toolchain (rustup toolchain install nightly)" >&2
    exit 1
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
    cargo install cargo-fuzz --locked
fi

# Seeds: the cmu25-small blob as `interaug export` writes it, plus
# synthetic models (fuzz/common/src/synth.rs).
mkdir -p target/seeds
(cd .. && cargo run --release -q -p interaug-exporter -- \
    export fixtures/cmu25-small -o fuzz/target/seeds/cmu25-small.postcard >/dev/null)
cargo run --release -q -p interaug-fuzz-common --bin fuzz-seeds -- \
    corpus target/seeds/cmu25-small.postcard

# The harness's own tests, including every input under fuzz/regressions/.
cargo test --release -q -p interaug-fuzz-common

# -a: debug assertions and overflow checks on (an arithmetic overflow is a
# crash). -s none: no sanitizer; the runtime's only unsafe code (the
# Cortex-M4/M7 and AVX-512 VNNI kernels) is not compiled into this x86-64
# baseline build, so what is looked for is panics, and without ASan the
# targets run about 5x faster.
for t in $targets; do
    echo "=== fuzz/smoke.sh: $t for $secs s ==="
    cargo +nightly fuzz run -a -s none "$t" "corpus/$t" -- \
        -max_total_time="$secs" -max_len=262144 -timeout=10 -rss_limit_mb=4096 \
        -print_final_stats=1
done
