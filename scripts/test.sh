#!/usr/bin/env bash
# The test suite, from a fresh clone: installs the Python peers, builds everything in release
# (one profile for tests, benchmarks and binaries), then runs every Rust test.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup_python.sh
export ZSEL_PYTHON="$PWD/.venv/bin/python"
export RAYON_NUM_THREADS="${RAYON_NUM_THREADS:-2}"
# End-to-end tests spawn the node binaries, so build them first.
cargo build --release --workspace --bins --locked
cargo test --release --workspace --locked "$@"
