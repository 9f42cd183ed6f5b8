#!/usr/bin/env bash
# Measures the README's results table: the sweep sweeps/results.toml
# (`volley plan` on every scenario of scenarios/, one at a time so that
# each plan has every core for its own time limit), merged, then one
# Markdown row per task from its sweep.csv (scripts/results-table.py).
# Usage: scripts/results.sh [DIR]   (default: a temporary folder; an
# existing DIR resumes: finished scenarios are skipped; needs python3)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cargo build --release --quiet
out=${1:-$(mktemp -d)}
./target/release/volley sweep sweeps/results.toml --out "$out" --jobs 1 >&2
./target/release/volley sweep --merge "$out" >&2
python3 scripts/results-table.py "$out"
[ $# -gt 0 ] || rm -rf "$out"
