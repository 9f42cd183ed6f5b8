#!/usr/bin/env bash
# Measures what the NLP's robustness term (`[plan] robustness_weight`,
# trajopt/src/objective.rs) buys (issue 15, item 4): `volley plan` on a copy
# of each scenario with `robustness_weight = w` set in its `[plan]`, the
# same `[robustness]` seeds for every weight, and one Markdown row per
# scenario and weight from plan.json: the chosen candidate's nominal
# verdict, its perturbed trials (achieved / trials, Wilson 95 % lower
# bound), the NLP objective and the balls' final free flights (s).
# KEY=goal_weight studies the goal-centring weight instead (any [plan] key).
# ROBUSTNESS="restitution = 0.1" (TOML lines) adds a [robustness] table to
# every copy, e.g. wider perturbations than the defaults.
# Usage: scripts/robustness-study.sh [-w "0 0.1 1 10"] [scenario.toml ...]
#        (default: the paper tasks and the lob task; needs python3)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
weights="0 0.1 1 10"
if [ "${1:-}" = "-w" ]; then weights=$2; shift 2; fi
files=("$@")
[ ${#files[@]} -gt 0 ] || files=(scenarios/paper-single-ball.toml scenarios/paper-two-by-two.toml scenarios/lob.toml)
cargo build --release --quiet
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "| scenario | weight | achieved | trials achieved | Wilson lower bound | objective | final flights (s) | plan time (s) |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- |"
for f in "${files[@]}"; do
    name=$(basename "$f" .toml)
    for w in $weights; do
        copy="$out/$name-w$w.toml"
        # Set the weight in the scenario's [plan] (or add the table).
        python3 - "$f" "$w" >"$copy" <<'PY'
import os, sys
path, w = sys.argv[1:3]
lines = open(path).read().splitlines()
key = f"{os.environ.get('KEY', 'robustness_weight')} = {w}"
if "[plan]" in (l.strip() for l in lines):
    i = [l.strip() for l in lines].index("[plan]")
    lines.insert(i + 1, key)
else:
    lines += ["", "[plan]", key]
extra = os.environ.get("ROBUSTNESS", "").strip()
if extra:
    lines += ["", "[robustness]"] + extra.splitlines()
print("\n".join(lines))
PY
        start=$(date +%s.%N)
        ./target/release/volley plan "$copy" --out "$out/$name-w$w" >"$out/$name-w$w.log" 2>&1 || true
        secs=$(python3 -c "import time; print(f'{time.time() - $start:.1f}')")
        python3 - "$out/$name-w$w/plan.json" "$name" "$w" "$secs" <<'PY'
import json, sys
path, name, w, secs = sys.argv[1:5]
try:
    d = json.load(open(path))
except Exception:
    print(f"| {name} | {w} | error | - | - | - | - | {secs} |")
    sys.exit()
c = d["candidates"][0] if d["candidates"] else {}
r = c.get("robustness") or {}
obj = (c.get("nlp") or {}).get("objective")
t = d.get("trajectory") or {}
flights = []
if t:
    T = t["t"][-1]
    for j in range(len(t["balls"])):
        last = [m["t"] for m in t["impacts"] if m["ball"] == j]
        flights.append(f"{T - max(last):.3f}" if last else "-")
trials = f"{r['achieved']}/{r['trials']}" if r else "-"
bound = f"{r['lower_bound']:.3f}" if r else "-"
objective = f"{obj:.4f}" if obj is not None else "-"
print(f"| {name} | {w} | {d['achieved']} | {trials} | {bound} | {objective} | {', '.join(flights)} | {secs} |")
PY
    done
done
