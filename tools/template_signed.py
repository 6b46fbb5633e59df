"""Where a template is too thin or too fat: the signed distance from points sampled on a
template to the true surface (+ outside, cm), by tenths of the true surface's height
(docs/benchmarks.md, issue 19, seventh part).

Run:
    python3 tools/template_signed.py TRUE.ply TEMPLATE.ply [MORE.ply ...]

Each template's surface is sampled at 20,000 points, each matched to the nearest of
400,000 points sampled on the true surface, whose triangle's normal gives the sign. The
nearest sample stands in for the nearest surface point, so the magnitudes are a few
hundredths of a centimetre above an exact point-to-triangle distance; the signs and the
pattern are what it is for. Reads the PLYs `tools/lbs_bounds.py` reads. Needs numpy.
"""
import sys

import numpy as np

from lbs_bounds import read_ply


def sample(v, f, n, rng):
    """`n` area-uniform points on the mesh, and their triangles' unit normals."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cross = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    idx = rng.choice(len(f), n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    p = (1 - s)[:, None] * a[idx] + (s * (1 - r2))[:, None] * b[idx] + (s * r2)[:, None] * c[idx]
    return p, cross[idx] / np.linalg.norm(cross[idx], axis=1, keepdims=True)


def nearest(p, q):
    """Index into `q` of each point of `p`'s nearest neighbour (brute force, in blocks)."""
    out = np.empty(len(p), dtype=int)
    qq = (q * q).sum(1)
    for i in range(0, len(p), 256):
        x = p[i:i + 256]
        out[i:i + 256] = ((x * x).sum(1)[:, None] - 2 * x @ q.T + qq[None]).argmin(1)
    return out


def main():
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    rng = np.random.default_rng(0)
    tv, tf = read_ply(sys.argv[1])
    ts, tn = sample(tv, tf, 400000, rng)
    edges = np.linspace(tv[:, 1].min(), tv[:, 1].max(), 11)
    for path in sys.argv[2:]:
        v, f = read_ply(path)
        p, _ = sample(v, f, 20000, rng)
        j = nearest(p, ts)
        d = ((p - ts[j]) * tn[j]).sum(1) * 100
        tenth = np.clip(np.searchsorted(edges, p[:, 1]) - 1, 0, 9)
        means = " ".join("%+.2f" % d[tenth == k].mean() for k in range(10))
        print("%s: signed mean %+.3f, median %+.3f, |mean| %.3f cm" % (path, d.mean(), np.median(d), np.abs(d).mean()))
        print("  mean by tenth of the height, feet to head: " + means)


if __name__ == "__main__":
    main()
