"""What linear blend skinning can reach on anny_cmu0101: the best static weights and the
best per-frame weights for a template, against the capture's dual-quaternion truth.

For each template vertex the candidate joints are those whose true weights touch the
vertex's closest triangle of the true template (`--hops 0`), grown by `--hops` steps along
the kinematic tree, or all joints (`--hops -1`). Weights are convex (non-negative, summing
to one), as SkinNet's softmax makes them. For each vertex the tool solves exactly
(a primal active-set QP):

* static: one weight vector fitted to the truth over all training frames, then applied
  to the test frames (the best any static weights can do, fitted as training would);
* per frame: a weight vector for each test frame on its own (the best any pose-dependent
  weights can do; an upper bound on what a pose-dependent field can gain).

It writes the posed test frames of each (and of the true weights and of the truth
carried onto the template, the template's own floor) as PLY folders under OUT, for
`vinecs eval RUN --posed OUT/static` and the like, and prints each one's mean
same-vertex distance. Needs NumPy (Debian's python3-numpy).

Run:
    python3 tools/lbs_bounds.py ANNY_DIR TEMPLATE.ply OUT [--hops 0]
"""
import argparse
import json
import os
import struct

import numpy as np


def read_ply(path):
    """Vertices [N, 3] and triangles [M, 3] of a PLY (ASCII or binary little-endian)."""
    with open(path, "rb") as f:
        header = []
        while True:
            line = f.readline().decode("latin1").strip()
            header.append(line)
            if line == "end_header":
                break
        binary = not any("ascii" in h for h in header)
        props, face_lists, element, counts = [], [], None, {}
        for h in header:
            s = h.split()
            if s[0] == "element":
                element = s[1]
                counts[element] = int(s[2])
            elif s[0] == "property" and element == "vertex":
                props.append((s[1], s[2]))
            elif s[0] == "property" and element == "face" and s[1] == "list":
                face_lists.append((s[2], s[3], s[4]))
        nv, nf = counts.get("vertex", 0), counts.get("face", 0)
        if not binary:
            rows = [f.readline().split() for _ in range(nv)]
            v = np.array([[float(x) for x in r[:3]] for r in rows])
            faces = [[int(x) for x in f.readline().split()[1:4]] for _ in range(nf)]
            return v, np.array(faces, dtype=int)
        types = {"float": "f4", "float32": "f4", "double": "f8", "uchar": "u1", "uint8": "u1",
                 "int": "i4", "int32": "i4", "uint": "u4"}
        dt = np.dtype([(n, "<" + types[t]) for t, n in props])
        vd = np.frombuffer(f.read(nv * dt.itemsize), dtype=dt)
        v = np.stack([vd["x"], vd["y"], vd["z"]], 1).astype(np.float64)
        faces = np.zeros((nf, 3), dtype=int)
        size = {t: np.dtype("<" + d).itemsize for t, d in types.items()}
        for i in range(nf):
            # Every list property of the face in order (e.g. texcoord after the indices).
            for count_type, item_type, name in face_lists or [("uchar", "int", "vertex_indices")]:
                c = int.from_bytes(f.read(size[count_type]), "little")
                data = f.read(size[item_type] * c)
                if name in ("vertex_indices", "vertex_index"):
                    faces[i] = struct.unpack("<%di" % c, data)[:3]
        return v, faces


def write_ply(path, v, faces):
    with open(path + ".tmp", "wb") as f:
        f.write(b"ply\nformat binary_little_endian 1.0\nelement vertex %d\n" % len(v))
        f.write(b"property float x\nproperty float y\nproperty float z\n")
        f.write(b"element face %d\nproperty list uchar int vertex_indices\nend_header\n" % len(faces))
        f.write(v.astype("<f4").tobytes())
        f.write(b"".join(b"\x03" + np.asarray(t, "<i4").tobytes() for t in faces))
    os.replace(path + ".tmp", path)


def closest_barycentric(p, a, b, c):
    """Barycentric weights of the point of triangle abc closest to p (Ericson's regions)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab @ ap, ac @ ap
    if d1 <= 0 and d2 <= 0:
        return np.array([1.0, 0, 0])
    bp = p - b
    d3, d4 = ab @ bp, ac @ bp
    if d3 >= 0 and d4 <= d3:
        return np.array([0, 1.0, 0])
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        t = d1 / (d1 - d3)
        return np.array([1 - t, t, 0])
    cp = p - c
    d5, d6 = ab @ cp, ac @ cp
    if d6 >= 0 and d5 <= d6:
        return np.array([0, 0, 1.0])
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        t = d2 / (d2 - d6)
        return np.array([1 - t, 0, t])
    va = d3 * d6 - d5 * d4
    if va <= 0 and d4 - d3 >= 0 and d5 - d6 >= 0:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return np.array([0, 1 - t, t])
    s = 1 / (va + vb + vc)
    return np.array([1 - (vb + vc) * s, vb * s, vc * s])


def simplex_qp(h, g, w, allowed, ridge=1e-10):
    """argmin ½wᵀhw − gᵀw with w ≥ 0, Σw = 1, w = 0 outside `allowed`; primal active set
    from the feasible start w. The ridge makes h definite where joints move alike."""
    n = len(g)
    h = h + ridge * (np.trace(h) / n + 1e-30) * np.eye(n)
    w = np.where(allowed, w, 0.0)
    w = w / w.sum()
    fixed = ~allowed | (w <= 0)
    for _ in range(500):
        free = np.nonzero(~fixed)[0]
        m = len(free)
        k = np.zeros((m + 1, m + 1))
        k[:m, :m] = h[np.ix_(free, free)]
        k[:m, m] = k[m, :m] = 1
        sol = np.linalg.solve(k, np.concatenate([g[free], [1.0]]))
        wf, lam = sol[:m], sol[m]
        if (wf >= -1e-15).all():
            w = np.zeros(n)
            w[free] = np.maximum(wf, 0)
            mu = h @ w - g + lam
            out = np.nonzero(fixed & allowed)[0]
            if len(out) == 0 or mu[out].min() >= -1e-12:
                return w
            fixed[out[np.argmin(mu[out])]] = False
        else:
            d = wf - w[free]
            neg = d < 0
            steps = np.where(neg, -w[free] / np.where(neg, d, 1), np.inf)
            j = np.argmin(steps)
            w = w.copy()
            w[free] += min(1.0, steps[j]) * d
            w[free[j]] = 0
            fixed[free[j]] = True
    raise RuntimeError("the active-set QP did not converge")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("capture", help="the anny_cmu0101 folder")
    ap.add_argument("template", help="a template of the same surface (PLY, rest pose)")
    ap.add_argument("out")
    ap.add_argument("--hops", type=int, default=0, help="-1: every joint")
    a = ap.parse_args()
    cap = a.capture
    tv, tf = read_ply(a.template)
    gv, gf = read_ply(f"{cap}/gt/template.ply")
    gw = json.load(open(f"{cap}/gt/weights.json"))
    names = gw["joint_names"]
    nj = len(names)
    true_w = np.zeros((len(gv), nj))
    for v, (ii, ww) in enumerate(zip(gw["indices"], gw["weights"])):
        true_w[v, ii] = ww
    joints = json.load(open(f"{cap}/joints_world.json"))
    skeleton = json.load(open(f"{cap}/skeleton.json"))
    if joints["joint_names"] != names or skeleton["joint_names"] != names:
        raise SystemExit(f"{cap}: joint names differ between weights, joints and skeleton")
    transforms = {fr["frame"]: np.array(fr["skinning_transforms"]) for fr in joints["frames"]}
    parents = skeleton["parents"]

    # Each template vertex follows its closest point on the true template.
    incident = [[] for _ in gv]
    for t, face in enumerate(gf):
        for i in face:
            incident[i].append(t)
    corners = np.zeros((len(tv), 3), dtype=int)
    bary = np.zeros((len(tv), 3))
    for v, p in enumerate(tv):
        near = np.argsort(((gv - p) ** 2).sum(1))[:4]
        best = np.inf
        for t in {t for i in near for t in incident[i]}:
            b = closest_barycentric(p, *gv[gf[t]])
            d = ((b @ gv[gf[t]] - p) ** 2).sum()
            if d < best:
                best, corners[v], bary[v] = d, gf[t], b

    def grow(js):
        js = set(js)
        for _ in range(a.hops):
            js |= {parents[j] for j in js if parents[j] >= 0} | {c for c in range(nj) if parents[c] in js}
        return js

    allowed = np.zeros((len(tv), nj), dtype=bool)
    for v in range(len(tv)):
        js = range(nj) if a.hops < 0 else grow(np.nonzero(true_w[corners[v]].max(0) > 0)[0])
        allowed[v, list(js)] = True
    carried_w = (true_w[corners] * bary[:, :, None]).sum(1)

    def candidates(frame):
        """[N, J, 3]: each vertex moved rigidly by each joint."""
        s = transforms[frame]
        return np.einsum("jab,nb->nja", s[:, :3, :3], tv) + s[None, :, :3, 3]

    def truth(frame):
        g, _ = read_ply(f"{cap}/gt/{frame:06d}.ply")
        return (g[corners] * bary[:, :, None]).sum(1)

    def fit(frames_c, frames_t, start):
        h = sum(np.matmul(c, c.transpose(0, 2, 1)) for c in frames_c)
        g = sum(np.matmul(c, t[:, :, None])[:, :, 0] for c, t in zip(frames_c, frames_t))
        return np.stack([simplex_qp(h[v], g[v], start[v], allowed[v]) for v in range(len(tv))])

    split = json.load(open(f"{cap}/frames.json"))
    train = [candidates(f) for f in split["train_frames"]]
    static = fit(train, [truth(f) for f in split["train_frames"]], carried_w)
    rows = {"true": [], "static": [], "perframe": [], "carried": []}
    for name in rows:
        os.makedirs(f"{a.out}/{name}", exist_ok=True)
    for frame in split["test_frames"]:
        c, t = candidates(frame), truth(frame)
        posed = {
            "true": np.einsum("nj,nja->na", carried_w, c),
            "static": np.einsum("nj,nja->na", static, c),
            "perframe": np.einsum("nj,nja->na", fit([c], [t], static), c),
            "carried": t,
        }
        for name, p in posed.items():
            rows[name].append(np.linalg.norm(p - t, axis=1).mean() * 100)
            write_ply(f"{a.out}/{name}/frame_{frame:04d}.ply", p, tf)
    print(f"candidate joints per vertex: mean {allowed.sum(1).mean():.2f}, most {allowed.sum(1).max()}")
    for name, r in rows.items():
        print(f"{name}: same-vertex distance {np.mean(r):.4f} cm over {len(r)} test frames")


if __name__ == "__main__":
    main()
