#!/usr/bin/env python3
"""PyTorch (eager, CPU, float32) reference of `vinecs bench train-step`.

Reproduces the workload of `train_step_benchmark` in
crates/vinecs-model/src/bench.rs so that its timing can be compared with PyTorch on the
same machine:

* SkinNet: PE(x) with L = 6 (39 values) joined with 40 pose features (79 inputs),
  weight-normalized layers 256-256-128-256-256 with softplus (beta = 100), the network
  input re-concatenated before hidden layer 2, a weight-normalized linear output to 24
  joints, softmax over joints. Written the plain way: the [poses * N, 79] input rows are
  materialized and the whole MLP runs on all rows at once (the Rust net factors the pose
  features into a per-pose bias instead; same function, fewer FLOPs in two layers).
* LBS of the N canonical points for 4 poses, projection into 8 pinhole cameras of
  512 x 512 pixels (Camera::look_at, OpenCV conventions) looking at the origin from
  radius 3.
* Rendering loss: barycentrics of 8 x 20000 pixel-sample centres recomputed from the
  projected triangle corners, interpolation of per-vertex colours, L1, mean over samples.
* Deviation Laplacian loss over the one-ring neighbour table.
* Backward, gradient values clipped to [-1, 1], Adam (lr 1e-3; burn's default
  epsilon 1e-5), timed per phase; median of the timed iterations.

The synthetic data and the network initialization use the same SplitMix64 generator and
the same draw order as the Rust benchmark, so the inputs are the same up to float
rounding (different libm / summation order).

Usage:
    python benches/pytorch_train_step.py --n 2500 10000 [--threads 2] [--out file.json]
"""

import argparse
import json
import math
import platform
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

# --------------------------------------------------------------------------------------
# SplitMix64, as `vinecs_model::nets::SeededRng`, vectorized over consecutive draws.
# --------------------------------------------------------------------------------------

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


class SeededRng:
    """SplitMix64 with the Rust crate's seeding (`seed ^ gamma`)."""

    def __init__(self, seed):
        self.state = np.uint64(seed) ^ _GAMMA

    def next_u64(self, count):
        """The next `count` raw 64-bit values, as a uint64 array."""
        with np.errstate(over="ignore"):
            k = np.arange(1, count + 1, dtype=np.uint64)
            z = self.state + k * _GAMMA
            z = (z ^ (z >> np.uint64(30))) * _MIX1
            z = (z ^ (z >> np.uint64(27))) * _MIX2
            z = z ^ (z >> np.uint64(31))
            self.state = self.state + np.uint64(count) * _GAMMA
        return z

    @staticmethod
    def to_uniform(raw, lo, hi):
        """Raw draws to f32 uniforms in [lo, hi), with the Rust f32 arithmetic."""
        u = (raw >> np.uint64(40)).astype(np.float32) / np.float32(1 << 24)
        lo = np.float32(lo)
        hi = np.float32(hi)
        return lo + (hi - lo) * u

    def uniform(self, count, lo, hi):
        return self.to_uniform(self.next_u64(count), lo, hi)


# --------------------------------------------------------------------------------------
# Synthetic data, as bench.rs.
# --------------------------------------------------------------------------------------


def sphere(n):
    """The lat-long sphere of bench.rs: positions [rows*cols, 3] f32, triangles [T, 3]."""
    cols = max(int(math.floor(math.sqrt(n * 2.0) + 0.5)), 4)  # f64::round, half away
    rows = max(n // cols, 3)
    pi = np.float32(math.pi)
    r = np.arange(rows, dtype=np.float32)
    c = np.arange(cols, dtype=np.float32)
    th = pi * (r + np.float32(0.5)) / np.float32(rows)
    ph = np.float32(2.0) * pi * c / np.float32(cols)
    th, ph = np.meshgrid(th, ph, indexing="ij")
    pts = np.stack(
        [
            np.float32(0.3) * np.sin(th) * np.cos(ph),
            np.float32(0.9) * np.cos(th),
            np.float32(0.3) * np.sin(th) * np.sin(ph),
        ],
        axis=-1,
    ).reshape(-1, 3).astype(np.float32)
    rr, cc = np.meshgrid(np.arange(rows - 1), np.arange(cols), indexing="ij")
    rr = rr.reshape(-1)
    cc = cc.reshape(-1)
    a = rr * cols + cc
    b = rr * cols + (cc + 1) % cols
    d = (rr + 1) * cols + cc
    e = (rr + 1) * cols + (cc + 1) % cols
    tris = np.stack([np.stack([a, d, b], 1), np.stack([b, d, e], 1)], 1).reshape(-1, 3)
    return pts, tris.astype(np.int64)


def random_transforms(poses, joints, rng):
    """Random small rigid transforms as row-major [poses, joints, 3, 4] f32."""
    draws = rng.next_u64(poses * joints * 7).reshape(-1, 7)
    axis = SeededRng.to_uniform(draws[:, 0:3], -1.0, 1.0).astype(np.float64)
    angle = SeededRng.to_uniform(draws[:, 3], -0.4, 0.4).astype(np.float64)
    t = SeededRng.to_uniform(draws[:, 4:7], -0.05, 0.05)
    length = np.linalg.norm(axis, axis=1, keepdims=True)
    ok = np.isfinite(length) & (length > 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = np.where(ok, axis / length, np.array([[0.0, 1.0, 0.0]]))  # normalize_or(Y)
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    s, c = np.sin(angle), np.cos(angle)
    omc = 1.0 - c
    m = np.empty((len(angle), 3, 3))
    m[:, 0, 0] = x * x * omc + c
    m[:, 0, 1] = x * y * omc - z * s
    m[:, 0, 2] = x * z * omc + y * s
    m[:, 1, 0] = x * y * omc + z * s
    m[:, 1, 1] = y * y * omc + c
    m[:, 1, 2] = y * z * omc - x * s
    m[:, 2, 0] = x * z * omc - y * s
    m[:, 2, 1] = y * z * omc + x * s
    m[:, 2, 2] = z * z * omc + c
    out = np.concatenate([m.astype(np.float32), t[:, :, None]], axis=2)
    return out.reshape(poses, joints, 3, 4)


def look_at(width, height, fov_x, centre, target, up):
    """`vinecs_capture::Camera::look_at`: (K, R, t) with x_c = R X + t, y down, z forward."""
    centre = np.asarray(centre, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - centre
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=np.float64))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rot = np.stack([right, down, forward], axis=0)  # rows are the camera axes
    fx = 0.5 * width / math.tan(0.5 * fov_x)
    k = np.array([[fx, 0.0, 0.5 * width], [0.0, fx, 0.5 * height], [0.0, 0.0, 1.0]])
    return k, rot, -(rot @ centre)


def neighbour_table(vertices, tris):
    """`NeighbourTable::from_triangles`: sorted one-rings padded to the largest valence."""
    a = tris.reshape(-1)
    b = np.roll(tris, -1, axis=1).reshape(-1)
    edges = np.concatenate([np.stack([a, b], 1), np.stack([b, a], 1)], 0)
    edges = np.unique(edges, axis=0)  # lexicographic: by vertex, then neighbour id
    count = np.bincount(edges[:, 0], minlength=vertices)
    width = max(int(count.max(initial=0)), 1)
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    slot = np.arange(len(edges)) - start[edges[:, 0]]
    indices = np.repeat(np.arange(vertices)[:, None], width, axis=1)
    weights = np.zeros((vertices, width), dtype=np.float32)
    indices[edges[:, 0], slot] = edges[:, 1]
    inv = np.where(count > 0, 1.0 / np.maximum(count, 1), 0.0).astype(np.float32)
    weights[edges[:, 0], slot] = inv[edges[:, 0]]
    return indices, weights, width


def delta_host(points, indices, weights):
    """Rest uniform Laplacian v_i - mean of the one ring, [N, 3] f32."""
    mean = (weights[:, :, None] * points[indices]).sum(1)
    has = (weights > 0.0).any(1)
    return np.where(has[:, None], points - mean, 0.0).astype(np.float32)


# --------------------------------------------------------------------------------------
# The network, as nets.rs (plain, non-factored evaluation).
# --------------------------------------------------------------------------------------


def positional_encoding(x, frequencies):
    """[x, sin(2^0 pi x), cos(2^0 pi x), ..., sin(2^(L-1) pi x), cos(2^(L-1) pi x)]."""
    parts = [x]
    for k in range(frequencies):
        scaled = x * (math.pi * float(1 << k))
        parts.append(torch.sin(scaled))
        parts.append(torch.cos(scaled))
    return torch.cat(parts, 1)


def positional_encoding_width(frequencies):
    return 3 + 6 * frequencies


def weight_norm_linear(d_in, d_out, rng):
    """nn.Linear with weight normalization w = g v / ||v||_row; v uniform in
    +-1/sqrt(d_in) from `rng` (row-major [out, in]), g = ||v||, zero bias."""
    bound = np.float32(1.0) / np.sqrt(np.float32(d_in))
    v = rng.uniform(d_in * d_out, -bound, bound).reshape(d_out, d_in)
    g = np.sqrt((v * v).sum(1, dtype=np.float32)).astype(np.float32)
    lin = nn.Linear(d_in, d_out)
    with torch.no_grad():
        lin.weight.copy_(torch.from_numpy(v))
        lin.bias.zero_()
    lin = nn.utils.parametrizations.weight_norm(lin, name="weight", dim=0)
    with torch.no_grad():
        lin.parametrizations.weight.original0.copy_(torch.from_numpy(g)[:, None])
        lin.parametrizations.weight.original1.copy_(torch.from_numpy(v))
    return lin


class SkinNet(nn.Module):
    """PE(x) (+) pose features -> MLP with a skip -> joint logits -> softmax."""

    def __init__(self, hidden, pose_dim, joints, seed, frequencies=6, skip_layer=2,
                 beta=100.0):
        super().__init__()
        rng = SeededRng(seed)
        self.frequencies = frequencies
        self.joints = joints
        self.skip_layer = skip_layer
        self.beta = beta
        d_in = positional_encoding_width(frequencies) + pose_dim
        layers = []
        prev = d_in
        for i, w in enumerate(hidden):
            width_in = prev + d_in if (i == skip_layer and i > 0) else prev
            layers.append(weight_norm_linear(width_in, w, rng))
            prev = w
        self.hidden = nn.ModuleList(layers)
        self.output = weight_norm_linear(prev, joints, rng)

    def forward(self, points, pose):
        n = points.shape[0]
        b = pose.shape[0]
        enc = positional_encoding(points, self.frequencies)  # [N, 39]
        x = torch.cat(
            [enc.unsqueeze(0).expand(b, n, -1), pose.unsqueeze(1).expand(b, n, -1)], 2
        ).reshape(b * n, -1)  # [B*N, 79], pose-major
        h = x
        for i, layer in enumerate(self.hidden):
            if i == self.skip_layer and i > 0:
                h = torch.cat([h, x], 1)
            h = F.softplus(layer(h), beta=self.beta)
        logits = self.output(h).reshape(b, n, self.joints)
        return torch.softmax(logits, 2)


# --------------------------------------------------------------------------------------
# Ops and losses, as ops.rs and losses.rs.
# --------------------------------------------------------------------------------------


def lbs(points, weights, transforms):
    """x_i = sum_j w_ij S_j [x_i; 1]: points [N,3], weights [B,N,J], S [B,J,3,4] -> [B,N,3]."""
    b, n, _ = weights.shape
    j = transforms.shape[1]
    blended = torch.matmul(weights, transforms.reshape(b, j, 12)).reshape(b, n, 3, 4)
    ones = torch.ones(n, 1, dtype=points.dtype, device=points.device)
    homo = torch.cat([points, ones], 1).reshape(1, n, 1, 4)
    return (blended * homo).sum(3)


def blended_linear(weights, transforms):
    """A_i = sum_j w_ij R_j, [B, N, 3, 3]."""
    b, n, _ = weights.shape
    j = transforms.shape[1]
    lin = transforms[:, :, 0:3, 0:3].reshape(b, j, 9)
    return torch.matmul(weights, lin).reshape(b, n, 3, 3)


def project(points, cam_k, cam_r, cam_t):
    """Pixel coordinates [B, V, N, 2] and depths [B, V, N] of points [B, N, 3]."""
    v = cam_k.shape[0]
    rt = cam_r.transpose(1, 2).unsqueeze(0)  # [1, V, 3, 3]
    xc = torch.matmul(points.unsqueeze(1), rt) + cam_t.reshape(1, v, 1, 3)  # [B, V, N, 3]
    kt = cam_k.transpose(1, 2).unsqueeze(0)
    hom = torch.matmul(xc, kt)
    uv = hom[..., 0:2] / hom[..., 2:3]
    depth = xc[..., 2]
    return uv, depth


def rendering_loss(colours, uv, corner_rows, centres, targets):
    """mean_s sum_rgb |sum_k lambda_k c_k - t| with barycentrics from the projected corners."""
    i, n, _ = uv.shape
    s = centres.shape[0]
    flat = uv.reshape(i * n, 2)
    p = [flat.index_select(0, corner_rows[k]) for k in range(3)]

    def cross(a, b):
        da = a - centres
        db = b - centres
        return da[:, 0:1] * db[:, 1:2] - da[:, 1:2] * db[:, 0:1]

    l0 = cross(p[1], p[2])
    l1 = cross(p[2], p[0])
    l2 = cross(p[0], p[1])
    area = l0 + l1 + l2
    lam = torch.cat([l0, l1, l2], 1) / area
    cflat = colours.reshape(i * n, colours.shape[2])
    rendered = None
    for k in range(3):
        term = cflat.index_select(0, corner_rows[k]) * lam[:, k:k + 1]
        rendered = term if rendered is None else rendered + term
    return ((rendered - targets).abs().sum() / s).reshape(1)


def laplacian_loss_deviation(points, rest_delta, blended, nb_index, nb_weight, has):
    """mean_i ||delta_i(v) - A_i delta_i(v_rest)||^2 over points [B, N, 3]."""
    b, n, _ = points.shape
    k = nb_weight.shape[2]
    nb = points.index_select(1, nb_index).reshape(b, n, k, 3)
    mean = (nb * nb_weight).sum(2)
    delta = (points - mean) * has
    rotated = (blended * rest_delta.reshape(1, n, 1, 3)).sum(3)
    return ((delta - rotated).square().sum() / (b * n)).reshape(1)


# --------------------------------------------------------------------------------------
# The benchmark.
# --------------------------------------------------------------------------------------


def standard_config(n_points):
    return dict(
        n_points=n_points,
        poses=4,
        inputs=79,
        hidden=[256, 256, 128, 256, 256],
        joints=24,
        views=8,
        pixel_samples=20000,
        laplacian=True,
        warmup=3,
        iterations=20,
        seed=0,
    )


def matmul_gflop(cfg):
    """bench.rs's count: the plain (non-factored) layer widths, forward + 2 backward GEMMs."""
    macs = 0
    prev = cfg["inputs"]
    for i, w in enumerate(cfg["hidden"]):
        inp = prev + cfg["inputs"] if i == 2 else prev
        macs += inp * w
        prev = w
    macs += prev * cfg["joints"]
    return macs * cfg["n_points"] * cfg["poses"] * 2.0 * 3.0 / 1e9


def rust_median(values):
    """bench.rs's median: element len/2 of the sorted values (upper median)."""
    v = sorted(values)
    return v[len(v) // 2] if v else 0.0


def train_step_benchmark(cfg, compile_net=False, device="cpu"):
    torch.manual_seed(cfg["seed"])
    rng = SeededRng(cfg["seed"])
    pts, tris = sphere(cfg["n_points"])
    n = len(pts)
    b = cfg["poses"]
    views = cfg["views"]
    frequencies = 6
    pose_dim = max(cfg["inputs"] - positional_encoding_width(frequencies), 0)

    net = SkinNet(cfg["hidden"], pose_dim, cfg["joints"], cfg["seed"], frequencies)
    forward = torch.compile(net) if compile_net else net
    points = torch.from_numpy(pts)
    pose = torch.from_numpy(rng.uniform(b * pose_dim, -1.0, 1.0).reshape(b, pose_dim))
    transforms = torch.from_numpy(random_transforms(b, cfg["joints"], rng))

    ks, rs, ts = [], [], []
    for v in range(views):
        a = 2.0 * math.pi * v / views
        k, r, t = look_at(512, 512, 0.8, [3.0 * math.cos(a), 0.2, 3.0 * math.sin(a)],
                          [0.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        ks.append(k)
        rs.append(r)
        ts.append(t)
    cam_k = torch.from_numpy(np.stack(ks).astype(np.float32))
    cam_r = torch.from_numpy(np.stack(rs).astype(np.float32))
    cam_t = torch.from_numpy(np.stack(ts).astype(np.float32))
    images = b * views

    # Pixel samples: random points inside random triangles at the starting pose.
    with torch.no_grad():
        w0 = net(points, pose)
        uv0, _ = project(lbs(points, w0, transforms), cam_k, cam_r, cam_t)
        uv0 = uv0.reshape(images * n, 2).numpy()
    s_per_view = cfg["pixel_samples"]
    draws = rng.next_u64(views * s_per_view * 7).reshape(views, s_per_view, 7)
    pb = (draws[:, :, 0] % np.uint64(b)).astype(np.int64)
    image = pb * views + np.arange(views)[:, None]
    tri = tris[(draws[:, :, 1] % np.uint64(len(tris))).astype(np.int64)]  # [V, S, 3]
    l1 = SeededRng.to_uniform(draws[:, :, 2], 0.0, 1.0)
    l2 = SeededRng.to_uniform(draws[:, :, 3], 0.0, 1.0)
    flip = l1 + l2 > np.float32(1.0)
    l1, l2 = np.where(flip, np.float32(1.0) - l1, l1), np.where(flip, np.float32(1.0) - l2, l2)
    lam = np.stack([np.float32(1.0) - l1 - l2, l1, l2], -1)  # [V, S, 3]
    rows = image[:, :, None] * n + tri  # [V, S, 3]
    centre = np.zeros((views, s_per_view, 2), dtype=np.float32)
    for k in range(3):
        centre += lam[:, :, k:k + 1] * uv0[rows[:, :, k]]
    centre += np.array([0.3, -0.2], dtype=np.float32)
    targets = SeededRng.to_uniform(draws[:, :, 4:7], 0.0, 1.0).reshape(-1, 3)
    rows = rows.reshape(-1, 3)
    corner_rows = [torch.from_numpy(np.ascontiguousarray(rows[:, k])) for k in range(3)]
    centres = torch.from_numpy(centre.reshape(-1, 2))
    targets = torch.from_numpy(np.ascontiguousarray(targets))
    colours = torch.from_numpy(rng.uniform(images * n * 3, 0.0, 1.0).reshape(images, n, 3))

    nb_idx, nb_w, width = neighbour_table(n, tris)
    rest_delta = torch.from_numpy(delta_host(pts, nb_idx, nb_w))
    nb_index = torch.from_numpy(nb_idx.reshape(-1).astype(np.int64))
    nb_weight = torch.from_numpy(nb_w.reshape(1, n, width, 1))
    has = torch.from_numpy((nb_w > 0.0).any(1).astype(np.float32).reshape(1, n, 1))

    # Inputs were drawn on the CPU (the same as the Rust benchmark's); the step runs on
    # `device`.
    dev = torch.device(device)
    net.to(dev)
    points, pose, transforms = points.to(dev), pose.to(dev), transforms.to(dev)
    cam_k, cam_r, cam_t = cam_k.to(dev), cam_r.to(dev), cam_t.to(dev)
    corner_rows = [r.to(dev) for r in corner_rows]
    centres, targets, colours = centres.to(dev), targets.to(dev), colours.to(dev)
    rest_delta, nb_index = rest_delta.to(dev), nb_index.to(dev)
    nb_weight, has = nb_weight.to(dev), has.to(dev)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)

    params = list(net.parameters())
    optim = torch.optim.Adam(params, lr=1e-3, betas=(0.9, 0.999), eps=1e-5)

    totals = []
    phases = {}
    losses = []
    for it in range(cfg["warmup"] + cfg["iterations"]):
        start = time.perf_counter()
        mark = [start]

        def lap(name):
            sync()  # GPU phases end when their kernels have run, not when they were queued
            now = time.perf_counter()
            if it >= cfg["warmup"]:
                phases.setdefault(name, []).append((now - mark[0]) * 1e3)
            mark[0] = now

        optim.zero_grad(set_to_none=True)  # fresh gradients, as burn's backward
        weights = forward(points, pose)
        lap("network")
        posed = lbs(points, weights, transforms)
        uv, _ = project(posed, cam_k, cam_r, cam_t)
        uv = uv.reshape(images, n, 2)
        lap("lbs_projection")
        loss = rendering_loss(colours, uv, corner_rows, centres, targets)
        lap("render_loss")
        if cfg["laplacian"]:
            blended = blended_linear(weights, transforms)
            loss = loss + laplacian_loss_deviation(posed, rest_delta, blended, nb_index,
                                                   nb_weight, has)
        lap("laplacian")
        value = loss.item()
        loss.backward()
        lap("backward")
        torch.nn.utils.clip_grad_value_(params, 1.0)
        optim.step()
        lap("optimizer")
        sync()
        if it >= cfg["warmup"]:
            totals.append((time.perf_counter() - start) * 1e3)
            losses.append(value)

    # The last iteration's (clipped) gradients are still there: check they reached
    # every network parameter.
    grad_ok = all(p.grad is not None and bool(torch.isfinite(p.grad).all()) for p in params)
    grad_nonzero = sum(int(p.grad is not None and bool((p.grad != 0).any())) for p in params)

    return dict(
        config=cfg,
        n_vertices=n,
        n_triangles=int(len(tris)),
        median_ms=rust_median(totals),
        min_ms=min(totals) if totals else float("nan"),
        max_ms=max(totals) if totals else float("nan"),
        phases_ms={k: rust_median(v) for k, v in sorted(phases.items())},
        matmul_gflop=matmul_gflop(cfg),
        loss_first=losses[0] if losses else float("nan"),
        loss_last=losses[-1] if losses else float("nan"),
        iterations_ms=totals,
        grads_finite=grad_ok,
        params_with_nonzero_grad=grad_nonzero,
        params=len(params),
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[2500, 10000],
                    help="canonical point counts N (default: 2500 10000)")
    ap.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    ap.add_argument("--warmup", type=int, default=3, help="untimed warm-up iterations")
    ap.add_argument("--iterations", type=int, default=20, help="timed iterations")
    ap.add_argument("--pixel-samples", type=int, default=20000,
                    help="sampled pixels per view (default 20000)")
    ap.add_argument("--views", type=int, default=8, help="camera views per step (default 8)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--compile", action="store_true",
                    help="torch.compile the network (default: eager; not exercised by the checks "
                         "this script was written with)")
    ap.add_argument("--device", default="cpu", help="torch device: cpu or cuda")
    ap.add_argument("--out", help="also write the JSON here")
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    torch.set_default_dtype(torch.float32)
    results = []
    for n in args.n:
        cfg = standard_config(n)
        cfg.update(warmup=args.warmup, iterations=args.iterations,
                   pixel_samples=args.pixel_samples, views=args.views, seed=args.seed)
        stats = train_step_benchmark(cfg, compile_net=args.compile, device=args.device)
        results.append(stats)
        ph = ", ".join(f"{k} {v:.1f}" for k, v in stats["phases_ms"].items())
        print(f"N={n} ({stats['n_vertices']} vertices): median {stats['median_ms']:.1f} ms "
              f"(min {stats['min_ms']:.1f}, max {stats['max_ms']:.1f}); {ph}; "
              f"loss {stats['loss_first']:.6f} -> {stats['loss_last']:.6f}",
              file=sys.stderr, flush=True)
    report = dict(
        benchmark="train_step (PyTorch eager reference of vinecs bench train-step)",
        torch_version=torch.__version__,
        numpy_version=np.__version__,
        python_version=platform.python_version(),
        threads=torch.get_num_threads(),
        compiled=args.compile,
        device=args.device,
        device_name=torch.cuda.get_device_name() if args.device.startswith("cuda") else platform.processor(),
        mkldnn=torch.backends.mkldnn.is_available(),
        results=results,
    )
    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
