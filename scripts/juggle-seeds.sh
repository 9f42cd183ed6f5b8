#!/usr/bin/env bash
# Runs `volley juggle` on one scenario in several perturbed worlds (issue
# 24's README figures): a copy of the scenario per seed, with
# `[robustness] seed = k` set (the table added, or its seed replaced), each
# run for DURATION seconds in real time, one Markdown row per seed from
# juggle.json: held, impacts, re-plan latency, worst slack, the windows
# taken by their backup, and the failure when it did not hold.
# `nominal` as a seed runs the scenario's own world (`--nominal`), `default`
# the scenario's perturbed world as written.
# Usage: scripts/juggle-seeds.sh SCENARIO.toml DURATION [SEED ...]
#        (default seeds 1-8; needs python3)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
[ $# -ge 2 ] || { echo "usage: $0 SCENARIO.toml DURATION [SEED ...]" >&2; exit 2; }
scenario=$1
duration=$2
shift 2
seeds=("$@")
[ ${#seeds[@]} -gt 0 ] || seeds=(1 2 3 4 5 6 7 8)
cargo build --release --quiet
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "| seed | held (s) | impacts (per ball) | re-plans median / p95 / max (ms) | worst slack (s) | backups | wall (s) | failure |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- |"
for seed in "${seeds[@]}"; do
    copy="$out/seed-$seed.toml"
    flags=()
    if [ "$seed" = nominal ] || [ "$seed" = default ]; then
        cp "$scenario" "$copy"
        [ "$seed" = default ] || flags=(--nominal)
    else
        python3 - "$scenario" "$seed" >"$copy" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
seed = sys.argv[2]
m = re.search(r"^\[robustness\][^\n]*\n", text, re.M)
if m is None:
    text = text.rstrip("\n") + f"\n\n[robustness]\nseed = {seed}\n"
else:
    body_end = re.search(r"^\[", text[m.end():], re.M)
    end = m.end() + (body_end.start() if body_end else len(text) - m.end())
    body = re.sub(r"^seed\s*=.*\n?", "", text[m.end():end], flags=re.M)
    text = text[: m.end()] + f"seed = {seed}\n" + body + text[end:]
print(text, end="")
PY
    fi
    start=$(date +%s.%N)
    ./target/release/volley juggle "$copy" --duration "$duration" --out "$out/run-$seed" "${flags[@]}" >/dev/null 2>&1 || true
    wall=$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$start" "$(date +%s.%N)")
    python3 - "$out/run-$seed/juggle.json" "$seed" "$wall" <<'PY'
import json, sys
path, seed, wall = sys.argv[1:]
try:
    d = json.load(open(path))
except OSError:
    print(f"| {seed} | - | - | - | - | - | {wall} | no juggle.json written |")
    sys.exit()
r = d["replans"]
ms = lambda v: "-" if v is None else f"{1000 * v:.0f}"
slack = "-" if r["worst_slack_s"] is None else f"{r['worst_slack_s']:.3f}"
backups = sum(1 for w in d.get("windows", []) if w.get("backup"))
per_ball = ", ".join(str(n) for n in d["impacts_per_ball"])
failure = (d["failure"] or "").replace("|", "/")
print(
    f"| {seed} | {d['held']:.2f} | {len(d['impacts'])} ({per_ball}) | "
    f"{ms(r['median_s'])} / {ms(r['p95_s'])} / {ms(r['max_s'])} | {slack} | "
    f"{backups} | {wall} | {failure} |"
)
PY
done
