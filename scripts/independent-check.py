#!/usr/bin/env python3
"""Runs a saved plan in worlds perturbed independently of Volley's own
generator, as issue 15's check does: each ball's start position moved by
up to ±2 cm per axis (uniform), its restitution by up to ±5 % (uniform,
clamped to (0, 1]), and a 2 % rotor-thrust noise (Volley's, drawn every
control period: `[robustness] thrust = 0.02` with the other σ at 0, and
`--trials 2`, two noise draws per world). With --normal the start and the
restitution are drawn as the spec's `[robustness]` defaults are (normal,
σ 2 cm, 5 cm/s and 5 %), by Python's generator, not Volley's. Prints the achieved count, the
rate with its Wilson 95 % interval, and the plan's own reported rate.

Usage: scripts/independent-check.py PLAN.json SCENARIO.toml [--worlds N] [--seed S] [--normal]
       (needs python3 ≥ 3.11 and a release build: cargo build --release)
"""
import argparse
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import tomllib


def value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def emit(doc):
    """A TOML text of `doc` (scalars first, then tables, arrays of tables)."""
    out = []
    for k, v in doc.items():
        if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict)):
            out.append(f"{k} = {value(v)}")
    for k, v in doc.items():
        if isinstance(v, dict):
            out.append(f"\n[{k}]")
            out += [f"{kk} = {value(x)}" for kk, x in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                out.append(f"\n[[{k}]]")
                out += [f"{kk} = {value(x)}" for kk, x in item.items()]
    return "\n".join(out) + "\n"


def wilson(k, n, z=1.96):
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("plan")
    ap.add_argument("scenario")
    ap.add_argument("--worlds", type=int, default=10)
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--normal", action="store_true")
    a = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    volley = os.path.join(root, "target", "release", "volley")
    base = tomllib.load(open(a.scenario, "rb"))
    defaults = base.get("ball_defaults", {})
    rng = random.Random(a.seed)
    achieved = trials = 0
    failures = []
    with tempfile.TemporaryDirectory() as tmp:
        for w in range(a.worlds):
            doc = json.loads(json.dumps(base))
            for ball in doc["balls"]:
                start = list(ball["start"])
                e = ball.get("restitution", defaults.get("restitution", 1.0))
                if a.normal:
                    for i in range(4):
                        start[i] += rng.gauss(0.0, 0.02 if i < 2 else 0.05)
                    e *= 1 + rng.gauss(0.0, 0.05)
                else:
                    for i in range(2):
                        start[i] += rng.uniform(-0.02, 0.02)
                    e *= 1 + rng.uniform(-0.05, 0.05)
                ball["start"] = start
                ball["restitution"] = min(1.0, max(1e-3, e))
            doc["robustness"] = {
                "trials": 2,
                "seed": w + 1,
                "start_position": 0.0,
                "start_velocity": 0.0,
                "restitution": 0.0,
                "thrust": 0.02,
            }
            path = os.path.join(tmp, f"world{w}.toml")
            open(path, "w").write(emit(doc))
            out = os.path.join(tmp, f"out{w}")
            r = subprocess.run(
                [volley, "evaluate", a.plan, "--scenario", path, "--out", out, "--trials", "2"],
                capture_output=True,
                text=True,
            )
            if r.returncode == 2:
                sys.exit(f"world {w}: {r.stderr.strip()}")
            ev = json.load(open(os.path.join(out, "evaluation.json")))
            for t in ev["trials"]:
                if t.get("cut_off"):
                    continue
                trials += 1
                achieved += t["achieved"]
                if not t["achieved"]:
                    failures.append(f"world {w}: {t['failure']}")
    lo, hi = wilson(achieved, trials)
    plan = json.load(open(a.plan))
    chosen = plan["candidates"][0] if plan["candidates"] else {}
    rep = chosen.get("robustness")
    reported = f"{rep['achieved']}/{rep['trials']} ({rep['rate']:.3f})" if rep else "-"
    inside = "-" if not rep else ("yes" if lo <= rep["rate"] <= hi else "no")
    print(
        f"{plan['scenario']}: independent {achieved}/{trials} ({achieved / max(trials, 1):.3f}, "
        f"95 % interval {lo:.3f}-{hi:.3f}); reported {reported}; reported inside: {inside}"
    )
    for f in failures:
        print("  " + f[:200])


if __name__ == "__main__":
    main()
