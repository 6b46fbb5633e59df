"""Writes a copy of a template PLY whose vertices are moved along their normals by a
smooth random field of a given mean |offset|: a template of known error, to measure how
much a template's error costs the posed result (docs/benchmarks.md, issue 19).

Run:
    python3 tools/perturb_template.py gt/template.ply 0.2 out.ply [--seed 0]
    python3 tools/perturb_template.py gt/template.ply 0.2 out.ply --uniform   # every vertex 0.2 cm out (negative: in)

The field is a sum of 12 plane waves with wavelengths of 10-30 cm and random directions
and phases, scaled so the mean |offset| is the given value in cm. Only binary
little-endian PLYs with float x, y, z and triangle faces are read; every other vertex
property is kept as is. Needs numpy.
"""
import argparse
import os

import numpy as np

TYPES = {"float": "<f4", "double": "<f8", "uchar": "u1", "int": "<i4", "uint": "<u4"}


def read_ply(path):
    data = open(path, "rb").read()
    end = data.find(b"end_header\n")
    if end < 0:
        raise SystemExit(f"{path}: no PLY header")
    end += len(b"end_header\n")
    lines = data[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in lines:
        raise SystemExit(f"{path}: only binary little-endian PLY is read")
    props, n_vertices, n_faces, element = [], 0, 0, None
    for line in lines:
        t = line.split()
        if t[:1] == ["element"]:
            element = t[1]
            if element == "vertex":
                n_vertices = int(t[2])
            elif element == "face":
                n_faces = int(t[2])
        elif t[:1] == ["property"] and element == "vertex":
            props.append((t[2], TYPES[t[1]]))
    vertex = np.dtype(props)
    body = end + n_vertices * vertex.itemsize
    if len(data) < body + n_faces * 13:
        raise SystemExit(f"{path}: truncated")
    vertices = np.frombuffer(data[end:body], dtype=vertex).copy()
    faces = np.frombuffer(data[body:body + n_faces * 13],
                          dtype=np.dtype([("n", "u1"), ("i", "<i4", 3)]))
    if (faces["n"] != 3).any():
        raise SystemExit(f"{path}: only triangle faces are read")
    return data[:end], vertices, faces["i"].astype(np.int64), data[body:]


def vertex_normals(p, tris):
    n = np.zeros_like(p)
    face = np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]])
    for k in range(3):
        np.add.at(n, tris[:, k], face)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mesh")
    ap.add_argument("offset_cm", type=float, help="mean |offset| in cm (with --uniform: the offset, outward)")
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--uniform", action="store_true",
                    help="move every vertex by offset_cm along its normal (a template uniformly too fat or too thin)")
    args = ap.parse_args()
    header, v, tris, rest = read_ply(args.mesh)
    p = np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float64)
    rng = np.random.default_rng(args.seed)
    k = rng.normal(size=(12, 3))
    k *= 2 * np.pi / (np.linalg.norm(k, axis=1, keepdims=True) * rng.uniform(0.1, 0.3, (12, 1)))
    field = np.sin(p @ k.T + rng.uniform(0, 2 * np.pi, 12)).sum(1)
    field *= args.offset_cm / 100 / np.abs(field).mean()
    if args.uniform:
        field = np.full(len(p), args.offset_cm / 100)
    q = p + vertex_normals(p, tris) * field[:, None]
    v["x"], v["y"], v["z"] = q[:, 0], q[:, 1], q[:, 2]
    tmp = args.out + ".tmp"
    with open(tmp, "wb") as f:
        f.write(header + v.tobytes() + rest)
    os.replace(tmp, args.out)
    print(f"{args.out}: {len(p)} vertices moved along their normals, mean |offset| "
          f"{np.abs(field).mean() * 100:.3f} cm, largest {np.abs(field).max() * 100:.3f} cm")


if __name__ == "__main__":
    main()
