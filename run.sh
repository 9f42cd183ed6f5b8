#!/usr/bin/env bash
# Installs missing system packages, then plans a task with no [sequence]
# (scenarios/thrown-in.toml): the sequencer proposes impact sequences, each is
# optimized, tracked in closed loop and tried in perturbed worlds; the best is
# chosen and out/thrown-in/plan.json written with its plots. Exit status:
# 0 achieved, 1 not achieved, 2 bad input.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
scripts/install-deps.sh
cargo run --release -- plan scenarios/thrown-in.toml --out out/thrown-in
