"""Asks whether what a user can see in the images ranks trained runs as the 3D error does:
the Spearman rank correlation, over a set of runs of one capture, between their Chamfer
against the ground truth and (a) their silhouette IoU against the capture's masks, (b)
their training silhouette loss over the last steps (docs/benchmarks.md, issue 16, tenth part).

Run, after `vinecs eval R --capture C --out E/R` (IoU on) for each run R:
    python3 tools/rank_runs.py --evals E --runs R1 R2 ... [--last 100]

Each E/R/metrics.json gives the Chamfer and the IoU (means over its frames); each
R/train/losses.jsonl gives the mean silhouette term of its final stage's last `--last`
steps. Prints a row per run (best Chamfer first) and the correlations. Stdlib only.
"""
import argparse
import json
import os
import sys


def mean(values):
    values = list(values)
    if not values:
        raise SystemExit("no values to average")
    return sum(values) / len(values)


def ranks(values):
    """Ranks from 0, ties given their mean rank."""
    order = sorted(range(len(values)), key=lambda i: values[i])
    result = [0.0] * len(values)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        for k in range(i, j + 1):
            result[order[k]] = (i + j) / 2
        i = j + 1
    return result


def spearman(a, b):
    """Pearson correlation of the ranks."""
    ra, rb = ranks(a), ranks(b)
    ma, mb = mean(ra), mean(rb)
    cov = sum((x - ma) * (y - mb) for x, y in zip(ra, rb))
    va = sum((x - ma) ** 2 for x in ra)
    vb = sum((y - mb) ** 2 for y in rb)
    return cov / (va * vb) ** 0.5 if va > 0 and vb > 0 else float("nan")


def eval_means(path):
    try:
        frames = json.load(open(path))["frames"]
    except (OSError, ValueError, KeyError) as e:
        raise SystemExit(f"{path}: not a vinecs eval metrics.json ({e})")
    ious = [f["iou"] for f in frames if f.get("iou") is not None]
    if not ious:
        raise SystemExit(f"{path}: no silhouette IoU (evaluated with --no-iou?)")
    return mean(f["chamfer_cm"] for f in frames), mean(ious)


def final_silhouette(path, last):
    records = []
    try:
        for line in open(path):
            r = json.loads(line)
            if "terms" in r and "silhouette" in r["terms"]:
                records.append(r)
    except (OSError, ValueError) as e:
        raise SystemExit(f"{path}: unreadable training log ({e})")
    if not records:
        raise SystemExit(f"{path}: no silhouette term logged")
    stage = records[-1]["stage"]
    tail = [r for r in records if r["stage"] == stage][-last:]
    return mean(r["terms"]["silhouette"] for r in tail)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--evals", required=True, help="folder of per-run eval outputs")
    p.add_argument("--runs", nargs="+", required=True, help="run folders")
    p.add_argument("--last", type=int, default=100, help="final-stage steps averaged")
    a = p.parse_args()
    if len(a.runs) < 3:
        raise SystemExit("need at least 3 runs to rank")
    rows = []
    for run in a.runs:
        name = os.path.basename(os.path.normpath(run))
        chamfer, iou = eval_means(os.path.join(a.evals, name, "metrics.json"))
        sil = final_silhouette(os.path.join(run, "train", "losses.jsonl"), a.last)
        rows.append((name, chamfer, iou, sil))
    rows.sort(key=lambda r: r[1])
    print(f"{'run':<24} {'Chamfer cm':>10} {'IoU':>8} {'train sil':>10}")
    for name, chamfer, iou, sil in rows:
        print(f"{name:<24} {chamfer:>10.3f} {iou:>8.4f} {sil:>10.4f}")
    chamfers = [r[1] for r in rows]
    print(f"Spearman, Chamfer vs 1 - IoU: {spearman(chamfers, [-r[2] for r in rows]):.2f}")
    print(f"Spearman, Chamfer vs final training silhouette term: "
          f"{spearman(chamfers, [r[3] for r in rows]):.2f}")


if __name__ == "__main__":
    sys.exit(main())
