#!/usr/bin/env bash
# Measures the README's results table: `volley plan` on every scenario of
# scenarios/ (or those given), then one Markdown row each from its plan.json
# and its summary: achieved by the chosen candidate (and its source), by the
# round-robin baseline (for scenarios without [sequence]), the chosen
# candidate's perturbed trials, the sequencer's time and the total time.
# Usage: scripts/results.sh [scenario.toml ...]   (needs python3)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cargo build --release --quiet
out=$(mktemp -d)
files=("$@")
[ ${#files[@]} -gt 0 ] || files=(scenarios/*.toml)
echo "| scenario | sequence | achieved (chosen) | round-robin achieved | trials achieved | sequencer | total |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
for f in "${files[@]}"; do
    name=$(basename "$f" .toml)
    log="$out/$name.log"
    ./target/release/volley plan "$f" --out "$out/$name" >"$log" 2>&1 || true
    python3 - "$out/$name/plan.json" "$log" "$name" <<'PY'
import json, re, sys
path, log, name = sys.argv[1:4]
text = open(log).read()
try:
    d = json.load(open(path))
except Exception:
    print(f"| {name} | - | error | - | - | - | - |")
    sys.exit()
c = d["candidates"]
chosen = c[0] if c else None
fixed = chosen is not None and chosen["source"] == "fixed"
rr = [x for x in c if x["source"] == "round-robin"]
rr_cell = "-" if fixed else ("yes" if rr and rr[0]["achieved"] else "no")
seq = "fixed" if fixed else f"{len(c)} candidates"
ach = "yes" if d["achieved"] else "no"
if chosen is not None:
    ach += f" ({chosen['source']}, {len(chosen['sequence'])} impacts)"
r = chosen.get("robustness") if chosen else None
trials = f"{r['achieved']}/{r['trials']}" if r else "-"
if r and r.get("cut_off"):
    trials += f" (+{r['cut_off']} cut off)"
m = re.search(r"candidate\(s\) in ([0-9.]+) s \(sequencer ([0-9.]+) s\)", text)
total, seqt = (m.group(1), m.group(2)) if m else ("?", "?")
seqt = "-" if fixed else f"{float(seqt):.2f} s"
print(f"| {name} | {seq} | {ach} | {rr_cell} | {trials} | {seqt} | {float(total):.1f} s |")
PY
done
rm -rf "$out"
