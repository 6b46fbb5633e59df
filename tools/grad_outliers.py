#!/usr/bin/env python3
"""Outlier gradients in training logs: for each `train/losses.jsonl` given, the steps of
each stage past its first SKIP whose gradient norm (`update.grad_norm`) exceeds K times the
stage's median norm, with their ratio and, where `term_gradients` logged them, the
terms' own norms.

    python3 tools/grad_outliers.py [--k 20] [--skip 30] RUN/train/losses.jsonl ...

The first steps of a stage are skipped: Adam's first steps from fresh moments are large
in every run.
"""
import argparse
import json
import sys


def outliers(path, k, skip):
    by_stage = {}
    with open(path) as f:
        for n, line in enumerate(f, 1):
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as e:
                sys.exit(f"{path}:{n}: not a JSON line ({e})")
            if rec.get("update"):
                by_stage.setdefault(rec["stage"], []).append(rec)
    found = []
    for stage, recs in by_stage.items():
        norms = sorted(r["update"]["grad_norm"] for r in recs)
        median = norms[len(norms) // 2]
        for r in recs:
            ratio = r["update"]["grad_norm"] / median if median > 0 else 0.0
            if r["step"] >= skip and ratio > k:
                found.append((stage, r["step"], ratio, r.get("term_grad_norms")))
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=float, default=20.0)
    ap.add_argument("--skip", type=int, default=30)
    ap.add_argument("logs", nargs="+")
    a = ap.parse_args()
    for path in a.logs:
        found = outliers(path, a.k, a.skip)
        print(f"{path}: {len(found)} outlier step(s)")
        for stage, step, ratio, terms in found:
            t = ""
            if terms:
                t = "  " + ", ".join(f"{n} {v:.3g}" for n, v in sorted(terms.items()))
            print(f"  {stage} step {step}: {ratio:.0f}x the stage's median{t}")


if __name__ == "__main__":
    main()
