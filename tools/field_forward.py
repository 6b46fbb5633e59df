"""Evaluates an exported vinecs skinning field with NumPy alone, from the files
`vinecs export --run RUN --network DIR` writes (docs/network-format.md), and checks it
against the reference weights in DIR/reference.safetensors.

Run:
    python3 tools/field_forward.py DIR

Prints the largest absolute difference between these weights and vinecs's, and exits 1
when it exceeds 1e-4. Import it to pose with the field elsewhere: `skin_weights(model,
tensors, points, pose_features)` gives the `[N, J]` weights over `model["joint_names"]`.
"""
import json
import struct
import sys

import numpy as np


def read_safetensors(path):
    """{name: float32 array} of a safetensors file (F32 tensors only)."""
    with open(path, "rb") as f:
        data = f.read()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + n])
    body = data[8 + n :]
    out = {}
    for name, t in header.items():
        if name == "__metadata__":
            continue
        if t["dtype"] != "F32":
            raise ValueError(f"{path}: tensor {name} is {t['dtype']}, not F32")
        a, b = t["data_offsets"]
        out[name] = np.frombuffer(body[a:b], dtype="<f4").reshape(t["shape"])
    return out


def positional_encoding(x, frequencies):
    """[x, sin(2^0 pi x), cos(2^0 pi x), ..., sin(2^(L-1) pi x), cos(2^(L-1) pi x)]."""
    parts = [x]
    for k in range(frequencies):
        s = x * (np.pi * 2.0**k)
        parts += [np.sin(s), np.cos(s)]
    return np.concatenate(parts, axis=1)


def softplus(x, beta):
    """log(1 + exp(beta x)) / beta, stable for large |beta x|."""
    bx = beta * x
    return (np.maximum(bx, 0.0) + np.log1p(np.exp(-np.abs(bx)))) / beta


def linear(tensors, name, x):
    """x W^T + b with the weight-normalized W = g v / |v| (per output row)."""
    v, g, b = (tensors[f"{name}.{p}"].astype(np.float64) for p in "vgb")
    w = v * (g / np.linalg.norm(v, axis=1))[:, None]
    return x @ w.T + b


def mlp(model, tensors, net, x):
    h = x
    for i in range(len(model["hidden"])):
        if model["skip_layer"] == i and i > 0:
            h = np.concatenate([h, x], axis=1)
        h = softplus(linear(tensors, f"{net}.hidden.{i}", h), model["beta"])
    return linear(tensors, f"{net}.output", h)


def pose_mask(locality, points):
    """Local pose conditioning's mask [N, P] (model["pose_locality"], docs/network-format.md)."""
    seg = np.asarray(locality["segments"], dtype=np.float64)  # [S, 2, 3]
    a, ab = seg[:, 0], seg[:, 1] - seg[:, 0]
    len2 = (ab * ab).sum(axis=1)
    rel = points[:, None, :] - a[None]
    t = np.where(len2 > 0, (rel * ab[None]).sum(axis=2) / np.where(len2 > 0, len2, 1), 0)
    t = np.clip(t, 0.0, 1.0)
    d = np.linalg.norm(rel - t[..., None] * ab[None], axis=2)  # [N, S]
    near = np.exp(-(((d - d.min(axis=1, keepdims=True)) / max(locality["falloff"], 1e-9)) ** 2))
    mask = np.ones((len(points), len(locality["visible"])))
    for f, vis in enumerate(locality["visible"]):
        if vis is not None:
            mask[:, f] = near[:, vis].max(axis=1) if len(vis) else 0.0
    return mask


def skin_weights(model, tensors, points, pose_features):
    """SkinNet's weights [N, J] for canonical points [N, 3] and one standardized pose
    feature vector [P] (a static field takes no pose features)."""
    enc = positional_encoding(points.astype(np.float64), model["pe_frequencies"])
    inputs = model["networks"]["skin"]["inputs"]
    if inputs != enc.shape[1]:
        pose = np.broadcast_to(pose_features.astype(np.float64), (len(points), len(pose_features)))
        if model.get("pose_locality"):
            pose = pose * pose_mask(model["pose_locality"], points.astype(np.float64))
        enc = np.concatenate([enc, pose], axis=1)
    logits = mlp(model, tensors, "skin", enc)
    logits -= logits.max(axis=1, keepdims=True)
    e = np.exp(logits)
    return e / e.sum(axis=1, keepdims=True)


def main():
    folder = sys.argv[1]
    with open(f"{folder}/model.json") as f:
        model = json.load(f)
    tensors = read_safetensors(f"{folder}/{model['parameters_file']}")
    ref = read_safetensors(f"{folder}/reference.safetensors")
    worst = 0.0
    for k, frame in enumerate(ref["reference_frames"].astype(int)):
        w = skin_weights(model, tensors, ref["points"], ref["pose_features"][frame])
        d = float(np.abs(w - ref["weights"][k]).max())
        print(f"frame {frame}: {w.shape[0]} points x {w.shape[1]} joints, max |difference| {d:.3e}")
        worst = max(worst, d)
    print(f"max |difference| {worst:.3e}")
    sys.exit(0 if worst <= 1e-4 else 1)


if __name__ == "__main__":
    main()
