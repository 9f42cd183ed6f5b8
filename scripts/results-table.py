#!/usr/bin/env python3
"""The README's results table from a merged sweep of sweeps/results.toml.

Usage: scripts/results-table.py DIR   (after `volley sweep --merge DIR`)

One Markdown row per row of DIR/sweep.csv, in its order (scenarios by
name): achieved by the chosen candidate (and its source), by the
round-robin baseline (for scenarios without [sequence]), the chosen
candidate's perturbed trials, the sequencer's time and the task's total
time; the details come from each task's DIR/tasks/KEY/plan.json and its
volley.log.
"""
import csv
import json
import os
import re
import sys


def row(dir_, r):
    name = r["scenario"]
    task = os.path.join(dir_, "tasks", r["key"])
    if r["exit_status"] == "":
        return f"| {name} | - | missing | - | - | - | - |"
    try:
        with open(os.path.join(task, "plan.json")) as f:
            d = json.load(f)
    except (OSError, ValueError):
        return f"| {name} | - | error | - | - | - | - |"
    try:
        with open(os.path.join(task, "volley.log")) as f:
            log = f.read()
    except OSError:
        log = ""
    c = d["candidates"]
    chosen = c[0] if c else None
    fixed = chosen is not None and chosen["source"] == "fixed"
    rr = [x for x in c if x["source"] == "round-robin"]
    rr_cell = "-" if fixed else ("yes" if rr and rr[0]["achieved"] else "no")
    seq = "fixed" if fixed else f"{len(c)} candidates"
    ach = "yes" if r["achieved"] == "true" else "no"
    if chosen is not None:
        ach += f" ({chosen['source']}, {len(chosen['sequence'])} impacts)"
    rb = chosen.get("robustness") if chosen else None
    trials = f"{rb['achieved']}/{rb['trials']}" if rb else "-"
    if rb and rb.get("cut_off"):
        trials += f" (+{rb['cut_off']} cut off)"
    m = re.search(r"candidate\(s\) in [0-9.]+ s \(sequencer ([0-9.]+) s\)", log)
    seqt = "-" if fixed or not m else f"{float(m.group(1)):.2f} s"
    total = f"{float(r['seconds']):.1f} s"
    return f"| {name} | {seq} | {ach} | {rr_cell} | {trials} | {seqt} | {total} |"


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__.strip().splitlines()[2])
    dir_ = sys.argv[1]
    with open(os.path.join(dir_, "sweep.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    print("| scenario | sequence | achieved (chosen) | round-robin achieved "
          "| trials achieved | sequencer | total |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(row(dir_, r))


if __name__ == "__main__":
    main()
