//! Networks, ops, losses and fused ops: values against explicit computations and
//! gradients against central finite differences on a tiny scene (an octahedron with two
//! joints seen by two 16×16 cameras).

use burn::module::Param;
use burn::tensor::{Device, Tensor, TensorData};
use glam::{DAffine3, DMat3, DVec3};
use vinecs_capture::Camera;
use vinecs_model::fused;
use vinecs_model::losses::*;
use vinecs_model::nets::*;
use vinecs_model::ops::*;

fn dev() -> Device {
    vinecs_model::default_device()
}

fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

fn close(a: f32, b: f32, rtol: f32, atol: f32) -> bool {
    (a - b).abs() <= atol + rtol * a.abs().max(b.abs())
}

fn small_mlp(fused: bool) -> MlpConfig {
    MlpConfig {
        hidden: vec![16, 16, 8, 16, 16],
        skip_layer: Some(2),
        beta: 100.0,
        frequencies: 2,
        fused,
    }
}

/// Checks the analytic gradient of `f` at `x0` against central differences on every
/// coordinate (`h` step).
fn check_grad<const D: usize>(
    name: &str,
    x0: &[f32],
    shape: [usize; D],
    h: f32,
    rtol: f32,
    atol: f32,
    f: impl Fn(Tensor<D>) -> Tensor<1>,
) {
    let d = dev();
    let x = Tensor::<D>::from_data(TensorData::new(x0.to_vec(), shape), &d).require_grad();
    let loss = f(x.clone());
    let grads = loss.backward();
    let g = host(x.grad(&grads).expect("gradient"));
    let eval = |v: Vec<f32>| -> f32 {
        f(Tensor::<D>::from_data(TensorData::new(v, shape), &d)).into_scalar()
    };
    let mut max_abs = 0.0f32;
    for gi in &g {
        max_abs = max_abs.max(gi.abs());
    }
    assert!(max_abs > 0.0, "{name}: gradient is identically zero");
    for i in 0..x0.len() {
        let mut p = x0.to_vec();
        p[i] += h;
        let mut m = x0.to_vec();
        m[i] -= h;
        let fd = (eval(p) - eval(m)) / (2.0 * h);
        assert!(
            close(fd, g[i], rtol, atol * max_abs.max(1.0)),
            "{name}[{i}]: finite difference {fd} vs analytic {}",
            g[i]
        );
    }
}

struct Scene {
    points: Vec<f32>,
    triangles: Vec<[u32; 3]>,
    cams: CameraTensors,
    cameras: Vec<Camera>,
    transforms: Tensor<4>,
    pose: Tensor<2>,
}

fn scene() -> Scene {
    let d = dev();
    let r = 0.5f32;
    let points = vec![
        r, 0.0, 0.0, -r, 0.0, 0.0, 0.0, r, 0.0, 0.0, -r, 0.0, 0.0, 0.0, r, 0.0, 0.0, -r,
    ];
    let triangles = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    let cameras: Vec<Camera> = [(2.5, 0.3, 0.4), (-0.6, 0.5, 2.4)]
        .iter()
        .enumerate()
        .map(|(i, &(x, y, z))| {
            Camera::look_at(
                &format!("c{i}"),
                16,
                16,
                0.6,
                DVec3::new(x, y, z),
                DVec3::ZERO,
                DVec3::Y,
            )
        })
        .collect();
    let t0 = DAffine3::from_mat3_translation(
        DMat3::from_axis_angle(DVec3::new(0.2, 1.0, 0.1).normalize(), 0.3),
        DVec3::new(0.02, -0.01, 0.03),
    );
    let t1 = DAffine3::from_mat3_translation(
        DMat3::from_axis_angle(DVec3::new(1.0, 0.0, 0.3).normalize(), -0.4),
        DVec3::new(-0.03, 0.05, 0.0),
    );
    let transforms = float_tensor(transforms_to_rows(&[t0, t1]), [1, 2, 3, 4], &d);
    Scene {
        points,
        triangles,
        cams: CameraTensors::from_cameras(&cameras, &d),
        cameras,
        transforms,
        pose: float_tensor(vec![0.3, -0.2, 0.5], [1, 3], &d),
    }
}

/// Canonical points → weights → posed points → `uv [2, 6, 2]`.
fn pipeline(net: &SkinNet, s: &Scene, points: Tensor<2>) -> (Tensor<3>, Tensor<3>, Tensor<3>) {
    let w = net.forward(points.clone(), s.pose.clone());
    let posed = lbs(points, w.clone(), s.transforms.clone());
    let (uv, _) = project(posed.clone(), &s.cams);
    (w, posed, uv.reshape([2, 6, 2]))
}

/// A tiny rasterizer (front triangle per pixel centre) on host `uv` and depths.
fn raster(s: &Scene, net: &SkinNet) -> PixelSamples {
    let d = dev();
    let pts = float_tensor(s.points.clone(), [6, 3], &d);
    let w = net.forward(pts.clone(), s.pose.clone());
    let posed = lbs(pts, w, s.transforms.clone());
    let (uv, z) = project(posed, &s.cams);
    let uv = host(uv);
    let z = host(z);
    let mut out = PixelSamples::default();
    for img in 0..2usize {
        for y in 0..16 {
            for x in 0..16 {
                let q = [x as f32 + 0.5, y as f32 + 0.5];
                let mut best: Option<(f32, [u32; 3])> = None;
                for t in &s.triangles {
                    let p: Vec<[f32; 2]> = t
                        .iter()
                        .map(|&v| {
                            [
                                uv[(img * 6 + v as usize) * 2],
                                uv[(img * 6 + v as usize) * 2 + 1],
                            ]
                        })
                        .collect();
                    let cr = |a: [f32; 2], b: [f32; 2]| {
                        (a[0] - q[0]) * (b[1] - q[1]) - (a[1] - q[1]) * (b[0] - q[0])
                    };
                    let l = [cr(p[1], p[2]), cr(p[2], p[0]), cr(p[0], p[1])];
                    let a = l[0] + l[1] + l[2];
                    if a.abs() < 1e-6 || l.iter().any(|&li| li / a < 0.05) {
                        continue; // keep samples away from edges (FD stays on one triangle)
                    }
                    let depth: f32 = (0..3).map(|k| l[k] / a * z[img * 6 + t[k] as usize]).sum();
                    if best.is_none_or(|b| depth < b.0) {
                        best = Some((depth, *t));
                    }
                }
                if let Some((_, t)) = best {
                    out.image.push(img as u32);
                    out.centre.push(q);
                    out.triangle.push(t);
                }
            }
        }
    }
    out
}

fn colours_host() -> Vec<f32> {
    (0..2 * 6 * 3)
        .map(|i| ((i * 37 % 17) as f32) / 17.0)
        .collect()
}

fn targets_for(samples: &PixelSamples) -> Vec<[f32; 3]> {
    // Far from any interpolated colour in [0, 1] so L1 stays on one side of its kink.
    (0..samples.len())
        .map(|i| {
            if i % 2 == 0 {
                [1.6, -0.7, 1.8]
            } else {
                [-0.5, 1.7, -0.9]
            }
        })
        .collect()
}

#[test]
fn softmax_weights_partition_unity() {
    let d = dev();
    let net = SkinNet::new(&small_mlp(false), 3, 5, 1, &d);
    let pts = float_tensor(
        (0..30).map(|i| (i as f32 * 0.37).sin()).collect(),
        [10, 3],
        &d,
    );
    let pose = float_tensor(vec![0.1, 0.2, 0.3, -0.4, 0.0, 0.9], [2, 3], &d);
    let w = host(net.forward(pts.clone(), pose));
    assert_eq!(w.len(), 2 * 10 * 5);
    for row in w.chunks(5) {
        let s: f32 = row.iter().sum();
        assert!((s - 1.0).abs() < 1e-5, "row sums to {s}");
        assert!(row.iter().all(|&x| x >= 0.0));
    }
    // Static ablation: same weights for every pose.
    let st = SkinNet::new(&small_mlp(false), 0, 5, 1, &d);
    let w = host(st.forward(pts, float_tensor(vec![0.0; 2], [2, 1], &d)));
    assert_eq!(&w[..50], &w[50..]);
}

/// The factored pose-conditioned forward equals the MLP on the joined rows, values and
/// gradients, with and without a per-point pose mask (local pose conditioning).
#[test]
fn conditioned_forward_matches_joined_rows() {
    let d = dev();
    for (fused, masked) in [(false, false), (true, false), (false, true), (true, true)] {
        let config = small_mlp(fused);
        let e = positional_encoding_width(config.frequencies);
        let mut rng = SeededRng::new(3);
        let mlp = Mlp::new(&config, e + 4, 5, &mut rng, &d);
        let pts = float_tensor(
            (0..21).map(|i| (i as f32 * 0.61).cos()).collect(),
            [7, 3],
            &d,
        );
        let enc = positional_encoding(pts, config.frequencies);
        let cond = float_tensor(
            (0..12).map(|i| (i as f32 * 0.9).sin()).collect(),
            [3, 4],
            &d,
        );
        let up = float_tensor(
            (0..3 * 7 * 5).map(|i| (i as f32 * 0.37).sin()).collect(),
            [21, 5],
            &d,
        );
        // Every parameter's gradient: hidden layers' v, g, b, then the output layer's.
        let grads_of = |out: Tensor<2>| {
            let g = (out * up.clone()).sum().backward();
            mlp.hidden
                .iter()
                .chain([&mlp.output])
                .flat_map(|l| {
                    [
                        host(l.v.val().grad(&g).expect("v grad")),
                        host(l.g.val().grad(&g).expect("g grad")),
                        host(l.b.val().grad(&g).expect("b grad")),
                    ]
                })
                .collect::<Vec<_>>()
        };
        // A mask [7, 4] with zeros, ones and fractions.
        let mask_host: Vec<f32> = (0..28)
            .map(|i| ((i as f32 * 1.3).sin() * 1.5).clamp(0.0, 1.0))
            .collect();
        let mask = masked.then(|| float_tensor(mask_host.clone(), [7, 4], &d));
        let joined = if masked {
            // Rows pose-major: pose b, point n: PE(x_n) ⊕ θ_b ⊙ mask_n.
            let (enc_h, cond_h) = (host(enc.clone()), host(cond.clone()));
            let rows: Vec<f32> = (0..3)
                .flat_map(|b| (0..7).map(move |n| (b, n)))
                .flat_map(|(b, n)| {
                    let pe = enc_h[n * e..(n + 1) * e].to_vec();
                    let th = (0..4).map(|k| cond_h[b * 4 + k] * mask_host[n * 4 + k]);
                    pe.into_iter().chain(th).collect::<Vec<_>>()
                })
                .collect();
            float_tensor(rows, [21, e + 4], &d)
        } else {
            pose_conditioned_input(enc.clone(), cond.clone())
        };
        let want_out = mlp.forward(joined);
        let got_out = mlp.forward_conditioned(enc, cond, mask);
        let (want, got) = (host(want_out.clone()), host(got_out.clone()));
        assert_eq!(want.len(), 3 * 7 * 5);
        for (k, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!(
                close(*a, *b, 1e-5, 1e-6),
                "fused {fused} masked {masked}, [{k}]: {a} vs {b}"
            );
        }
        let (want_g, got_g) = (grads_of(want_out), grads_of(got_out));
        for (p, (a, b)) in got_g.iter().zip(&want_g).enumerate() {
            assert_eq!(a.len(), b.len());
            let scale = b.iter().fold(1e-3f32, |m, x| m.max(x.abs()));
            for (x, y) in a.iter().zip(b) {
                assert!(
                    close(*x, *y, 1e-3, 1e-5 * scale),
                    "fused {fused} masked {masked}, parameter {p}: {x} vs {y}"
                );
            }
        }
    }
}

#[test]
fn weight_norm_matches_explicit() {
    let d = dev();
    let mut rng = SeededRng::new(3);
    let layer = WeightNormLinear::new(4, 3, &mut rng, &d);
    let layer = WeightNormLinear {
        g: Param::from_tensor(float_tensor(vec![0.5, -2.0, 1.5], [3], &d)),
        b: Param::from_tensor(float_tensor(vec![0.1, 0.2, -0.3], [3], &d)),
        ..layer
    };
    let v = host(layer.v.val());
    let x = [0.3f32, -1.0, 2.0, 0.7];
    let y = host(layer.forward(float_tensor(x.to_vec(), [1, 4], &d)));
    for o in 0..3 {
        let row = &v[o * 4..o * 4 + 4];
        let norm = row.iter().map(|a| a * a).sum::<f32>().sqrt();
        let g = [0.5, -2.0, 1.5][o];
        let b = [0.1, 0.2, -0.3][o];
        let want: f32 = row
            .iter()
            .zip(&x)
            .map(|(a, xi)| g * a / norm * xi)
            .sum::<f32>()
            + b;
        assert!(close(y[o], want, 1e-5, 1e-6), "{} vs {want}", y[o]);
    }
}

#[test]
fn positional_encoding_layout() {
    let d = dev();
    let p = [0.1f32, -0.25, 0.4];
    let e = host(positional_encoding(float_tensor(p.to_vec(), [1, 3], &d), 3));
    assert_eq!(e.len(), positional_encoding_width(3));
    assert_eq!(&e[..3], &p);
    for k in 0..3 {
        for c in 0..3 {
            let a = std::f32::consts::PI * (1 << k) as f32 * p[c];
            assert!(close(e[3 + 6 * k + c], a.sin(), 1e-5, 1e-6));
            assert!(close(e[3 + 6 * k + 3 + c], a.cos(), 1e-5, 1e-6));
        }
    }
}

#[test]
fn softplus_is_stable_and_exact() {
    let d = dev();
    let xs = vec![-1e4f32, -50.0, -0.01, 0.0, 0.003, 50.0, 1e4];
    let y = host(softplus_beta(float_tensor(xs.clone(), [7], &d), 100.0));
    for (&x, &v) in xs.iter().zip(&y) {
        let want = ((100.0 * x as f64).exp().ln_1p() / 100.0) as f32;
        let want = if x > 10.0 { x } else { want };
        assert!(v.is_finite());
        assert!(
            close(v, want, 1e-5, 1e-9),
            "softplus({x}) = {v}, want {want}"
        );
    }
    // Gradient stays finite (σ(βx)) at extreme inputs.
    let x = float_tensor(xs, [7], &d).require_grad();
    let g = host(
        x.grad(&softplus_beta(x.clone(), 100.0).sum().backward())
            .unwrap(),
    );
    assert!(
        g.iter()
            .all(|v| v.is_finite() && (-1e-6..=1.0 + 1e-6).contains(v))
    );
    assert!((g[0]).abs() < 1e-6 && (g[6] - 1.0).abs() < 1e-6);
}

#[test]
fn lbs_matches_skeleton_crate() {
    use vinecs_skeleton::{SkinWeights, linear_blend_skinning};
    let d = dev();
    let mut rng = SeededRng::new(9);
    let (n, j) = (20usize, 4usize);
    let rest: Vec<[f32; 3]> = (0..n)
        .map(|_| {
            [
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
            ]
        })
        .collect();
    let mut dense = Vec::new();
    for _ in 0..n {
        let row: Vec<f32> = (0..j).map(|_| rng.uniform(0.0, 1.0)).collect();
        let s: f32 = row.iter().sum();
        dense.extend(row.iter().map(|x| x / s));
    }
    let ts: Vec<DAffine3> = (0..j)
        .map(|k| {
            DAffine3::from_mat3_translation(
                DMat3::from_axis_angle(
                    DVec3::new(1.0, k as f64, 0.5).normalize(),
                    0.3 * k as f64 + 0.1,
                ),
                DVec3::new(0.1 * k as f64, -0.2, 0.05),
            )
        })
        .collect();
    let mut want = vec![[0.0f32; 3]; n];
    linear_blend_skinning(
        &rest,
        &SkinWeights::from_dense(&dense, j).unwrap(),
        &ts,
        &mut want,
    )
    .unwrap();
    let got = host(lbs(
        float_tensor(rest.iter().flat_map(|p| *p).collect(), [n, 3], &d),
        float_tensor(dense, [1, n, j], &d),
        float_tensor(transforms_to_rows(&ts), [1, j, 3, 4], &d),
    ));
    for i in 0..n {
        for c in 0..3 {
            assert!(close(got[i * 3 + c], want[i][c], 1e-5, 1e-5));
        }
    }
}

#[test]
fn projection_matches_camera() {
    let s = scene();
    let d = dev();
    let pts = vec![0.1f32, 0.2, -0.3, -0.4, 0.0, 0.25];
    let (uv, z) = project(float_tensor(pts.clone(), [1, 2, 3], &d), &s.cams);
    let (uv, z) = (host(uv), host(z));
    for (v, cam) in s.cameras.iter().enumerate() {
        for i in 0..2 {
            let p = cam.project(DVec3::new(
                pts[3 * i] as f64,
                pts[3 * i + 1] as f64,
                pts[3 * i + 2] as f64,
            ));
            assert!(close(uv[(v * 2 + i) * 2], p.x as f32, 1e-5, 1e-4));
            assert!(close(uv[(v * 2 + i) * 2 + 1], p.y as f32, 1e-5, 1e-4));
            assert!(close(z[v * 2 + i], p.z as f32, 1e-5, 1e-5));
        }
    }
}

#[test]
fn rendering_loss_gradients() {
    let s = scene();
    let d = dev();
    let net = SkinNet::new(&small_mlp(false), 3, 2, 5, &d);
    let samples = raster(&s, &net);
    assert!(samples.len() > 10, "only {} samples", samples.len());
    let targets = targets_for(&samples);
    let col = colours_host();
    // Colours.
    check_grad("render/colours", &col, [2, 6, 3], 1e-2, 1e-3, 1e-4, |c| {
        let (_, _, uv) = pipeline(&net, &s, float_tensor(s.points.clone(), [6, 3], &d));
        rendering_loss(c, uv, &samples, &targets)
    });
    // Canonical vertex positions (through SkinNet, LBS, projection, barycentrics).
    check_grad("render/points", &s.points, [6, 3], 1e-3, 2e-2, 2e-3, |p| {
        let (_, _, uv) = pipeline(&net, &s, p);
        rendering_loss(
            float_tensor(col.clone(), [2, 6, 3], &d),
            uv,
            &samples,
            &targets,
        )
    });
    // Network parameters: the first layer's direction and the output bias.
    check_net_params("render", &net, |n| {
        let (_, _, uv) = pipeline(n, &s, float_tensor(s.points.clone(), [6, 3], &d));
        rendering_loss(
            float_tensor(col.clone(), [2, 6, 3], &d),
            uv,
            &samples,
            &targets,
        )
    });
}

/// Gradient checks on SkinNet parameters: the output layer's bias and a few entries of the
/// first layer's `v`, by perturbing the parameter and rebuilding the network.
fn check_net_params(name: &str, net: &SkinNet, f: impl Fn(&SkinNet) -> Tensor<1>) {
    let d = dev();
    let grads = f(net).backward();
    let gb = host(net.mlp.output.b.val().grad(&grads).expect("bias grad"));
    let gv = host(net.mlp.hidden[0].v.val().grad(&grads).expect("v grad"));
    let b0 = host(net.mlp.output.b.val());
    let v0 = host(net.mlp.hidden[0].v.val());
    let vshape = net.mlp.hidden[0].v.val().dims();
    let with = |b: Vec<f32>, v: Vec<f32>| {
        let mut n = net.clone();
        n.mlp.output.b = Param::from_tensor(float_tensor(b, [b0.len()], &d));
        n.mlp.hidden[0].v = Param::from_tensor(float_tensor(v, vshape, &d));
        f(&n).into_scalar::<f32>()
    };
    let h = 2e-3f32;
    let scale = gb.iter().chain(&gv).fold(1e-3f32, |m, x| m.max(x.abs()));
    for i in 0..b0.len() {
        let (mut p, mut m) = (b0.clone(), b0.clone());
        p[i] += h;
        m[i] -= h;
        let fd = (with(p, v0.clone()) - with(m, v0.clone())) / (2.0 * h);
        assert!(
            close(fd, gb[i], 3e-2, 1e-4 + 3e-3 * scale),
            "{name}/bias[{i}]: fd {fd} vs {}",
            gb[i]
        );
    }
    for i in (0..v0.len()).step_by(v0.len() / 7 + 1) {
        let (mut p, mut m) = (v0.clone(), v0.clone());
        p[i] += h;
        m[i] -= h;
        let fd = (with(b0.clone(), p) - with(b0.clone(), m)) / (2.0 * h);
        assert!(
            close(fd, gv[i], 3e-2, 1e-4 + 3e-3 * scale),
            "{name}/v[{i}]: fd {fd} vs {}",
            gv[i]
        );
    }
}

fn silhouette_targets(s: &Scene, net: &SkinNet) -> SilhouetteTargets {
    let d = dev();
    let (_, _, uv) = pipeline(net, s, float_tensor(s.points.clone(), [6, 3], &d));
    let uvh = host(uv);
    // A smooth synthetic distance map: distance to a circle of radius 3 around (7.3, 8.6).
    let dist: Vec<f32> = (0..256)
        .map(|i| {
            let (x, y) = ((i % 16) as f32 + 0.5, (i / 16) as f32 + 0.5);
            (((x - 7.3).powi(2) + (y - 8.6).powi(2)).sqrt() - 3.0).abs() + 0.1 * x
        })
        .collect();
    let mut t = SilhouetteTargets {
        width: 16,
        height: 16,
        distance: vec![dist.clone(), dist],
        ..Default::default()
    };
    for img in 0..2u32 {
        let boundary: Vec<u32> = (0..6).collect();
        for &v in &boundary {
            t.boundary.push((img, v));
        }
        let proj: Vec<[f32; 2]> = (0..6)
            .map(|v| {
                [
                    uvh[(img as usize * 6 + v) * 2],
                    uvh[(img as usize * 6 + v) * 2 + 1],
                ]
            })
            .collect();
        let contour = [[4.5f32, 8.5], [10.5, 8.5], [7.5, 5.5], [7.5, 11.5]];
        match_contour_pixels(
            img,
            &proj,
            &boundary,
            &contour,
            20.0,
            &mut t.contour_matches,
        );
    }
    t
}

#[test]
fn silhouette_loss_gradients() {
    let s = scene();
    let d = dev();
    let net = SkinNet::new(&small_mlp(false), 3, 2, 5, &d);
    let t = silhouette_targets(&s, &net);
    assert_eq!(t.contour_matches.len(), 8);
    check_grad(
        "silhouette/points",
        &s.points,
        [6, 3],
        1e-3,
        2e-2,
        2e-3,
        |p| {
            let (_, _, uv) = pipeline(&net, &s, p);
            silhouette_loss(uv, &t)
        },
    );
    // Term 1 alone on uv: gradient = 2 d ∇d (checked by differences on uv directly).
    let uv0 = host(pipeline(&net, &s, float_tensor(s.points.clone(), [6, 3], &d)).2);
    let t1 = SilhouetteTargets {
        contour_matches: vec![],
        ..t.clone()
    };
    check_grad("silhouette/uv", &uv0, [2, 6, 2], 1e-3, 1e-2, 1e-3, |uv| {
        silhouette_loss(uv, &t1)
    });
    check_net_params("silhouette", &net, |n| {
        let (_, _, uv) = pipeline(n, &s, float_tensor(s.points.clone(), [6, 3], &d));
        silhouette_loss(uv, &t)
    });
}

#[test]
fn mask_edge_targets_put_the_silhouette_optimum_on_the_edge_and_pixel_centres_half_a_pixel_inside()
{
    use vinecs_capture::image::Image;
    use vinecs_model::config::SilhouetteTarget;
    use vinecs_model::data::GtView;
    // A 4×3-pixel foreground block, pixels x 2..6 and y 3..6 of a 10×8 image.
    let mask = Image::from_fn(10, 8, |x, y| (2..6).contains(&x) && (3..6).contains(&y));
    let rgb = Image::from_fn(10, 8, |_, _| [0.5f32; 3]);
    let centres = GtView::new(&mask, &rgb, 1.0, SilhouetteTarget::PixelCentres, 0.0);
    let edge = GtView::new(&mask, &rgb, 1.0, SilhouetteTarget::MaskEdge, 0.0);
    // `outline` shares `mask_edge`'s targets; it differs in the boundary vertices it pulls.
    let outline = GtView::new(&mask, &rgb, 1.0, SilhouetteTarget::Outline, 0.0);
    assert_eq!(
        (&outline.distance, &outline.contour),
        (&edge.distance, &edge.contour)
    );
    assert_eq!(outline.target, SilhouetteTarget::Outline);
    let at = |v: &GtView, x: usize, y: usize| v.distance[y * 10 + x];
    // Pixel (5, 4) is on the contour; (6, 4) is its background neighbour.
    assert_eq!((at(&centres, 5, 4), at(&centres, 6, 4)), (0.0, 1.0));
    assert_eq!(
        [
            at(&edge, 5, 4),
            at(&edge, 6, 4),
            at(&edge, 3, 4),
            at(&edge, 8, 4)
        ],
        [0.5, -0.5, 1.5, -2.5]
    );
    assert_eq!(centres.contour.len(), 10);
    assert_eq!(edge.contour.len(), 10);
    assert!(centres.contour.contains(&[5.5, 4.5]));
    // An edge pixel's target is on its outer edge, a corner pixel's on its outer corner.
    for p in [[6.0, 4.5], [6.0, 3.0], [2.0, 6.0], [3.5, 3.0]] {
        assert!(edge.contour.contains(&p), "{p:?} in {:?}", edge.contour);
    }
    let d = dev();
    let loss_at = |v: &GtView, x: f32| {
        let targets = SilhouetteTargets {
            width: 10,
            height: 8,
            distance: vec![v.distance.clone()],
            boundary: vec![(0, 0)],
            contour_matches: vec![],
        };
        host(silhouette_loss(
            float_tensor(vec![x, 4.5], [1, 1, 2], &d),
            &targets,
        ))[0]
    };
    // A boundary vertex on the mask's edge (x = 6) costs nothing with `mask_edge` and a
    // quarter of a square pixel with pixel centres, whose optimum is half a pixel inside.
    assert!(loss_at(&edge, 6.0).abs() < 1e-6);
    assert!((loss_at(&centres, 6.0) - 0.25).abs() < 1e-6);
    assert!(loss_at(&centres, 5.5).abs() < 1e-6);
    assert!((loss_at(&edge, 5.5) - 0.25).abs() < 1e-6);

    // An inset moves both targets inward: half a pixel gives the pixel centres' contour
    // targets and optimum, a quarter pixel puts the optimum between edge and centres.
    let half = GtView::new(&mask, &rgb, 1.0, SilhouetteTarget::MaskEdge, 0.5);
    let mut a = half.contour.clone();
    let mut b = centres.contour.clone();
    a.sort_by(|p, q| p.partial_cmp(q).unwrap());
    b.sort_by(|p, q| p.partial_cmp(q).unwrap());
    assert_eq!(a, b);
    assert_eq!([at(&half, 5, 4), at(&half, 6, 4)], [0.0, -1.0]);
    assert!(loss_at(&half, 5.5).abs() < 1e-6);
    let quarter = GtView::new(&mask, &rgb, 1.0, SilhouetteTarget::Outline, 0.25);
    assert!(loss_at(&quarter, 5.75).abs() < 1e-6);
    assert!((loss_at(&quarter, 6.0) - 0.0625).abs() < 1e-6);
    for p in [[5.75, 4.5], [5.75, 3.25], [2.25, 5.75]] {
        assert!(
            quarter.contour.contains(&p),
            "{p:?} in {:?}",
            quarter.contour
        );
    }
}

#[test]
fn coverage_puts_the_targets_on_the_edge_within_pixels() {
    use vinecs_capture::image::Image;
    use vinecs_model::config::SilhouetteTarget;
    use vinecs_model::data::GtView;
    // Foreground x < 5.3 (a vertical edge 0.3 pixel into pixel 5), rows 2..14 of 12×16.
    let coverage = Image::from_fn(12, 16, |x, y| {
        if (2..14).contains(&y) {
            (5.3 - x as f32).clamp(0.0, 1.0)
        } else {
            0.0
        }
    });
    let rgb = Image::from_fn(12, 16, |_, _| [0.5f32; 3]);
    for inset in [0.0, 0.3] {
        let v = GtView::from_coverage(&coverage, &rgb, 1.0, SilhouetteTarget::MaskEdge, inset);
        // Pixel 5 is 30 % covered: the contour is pixel 4, whose target sits on x = 5.3.
        for y in 5..11 {
            let d4 = v.distance[y * 12 + 4];
            let d5 = v.distance[y * 12 + 5];
            let zero = 4.5 + d4 / (d4 - d5);
            assert!(
                (zero - (5.3 - inset)).abs() < 0.1,
                "row {y}: zero at {zero}"
            );
            let t = v
                .contour
                .iter()
                .find(|p| p[1] == y as f32 + 0.5 && p[0] > 4.0)
                .unwrap();
            assert!((t[0] - (5.3 - inset)).abs() < 0.1, "row {y}: target {t:?}");
        }
        // The binary mask's targets (its edge at x = 5, the half-way point) for comparison.
        let mask = coverage.map(|c| c > 0.5);
        let b = GtView::new(&mask, &rgb, 1.0, SilhouetteTarget::MaskEdge, inset);
        assert!(b.contour.contains(&[5.0 - inset, 7.5]));
    }
    let binary = coverage.map(|c| if c > 0.5 { 1.0 } else { 0.0 });
    let a = GtView::from_coverage(&binary, &rgb, 1.0, SilhouetteTarget::MaskEdge, 0.3);
    let b = GtView::new(
        &binary.map(|c| c > 0.5),
        &rgb,
        1.0,
        SilhouetteTarget::MaskEdge,
        0.3,
    );
    assert_eq!((a.distance, a.contour), (b.distance, b.contour));
}

#[test]
fn laplacian_losses_gradients_and_rigid_invariance() {
    let s = scene();
    let d = dev();
    let net = SkinNet::new(&small_mlp(false), 3, 2, 5, &d);
    let table = NeighbourTable::from_triangles(6, &s.triangles);
    assert_eq!(table.width, 4);
    let rest: Vec<[f32; 3]> = s.points.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let rest_delta = float_tensor(table.delta_host(&rest), [6, 3], &d);
    let dev_loss = |n: &SkinNet, p: Tensor<2>| {
        let (w, posed, _) = pipeline(n, &s, p);
        let a = blended_linear(w, s.transforms.clone());
        laplacian_loss_deviation(posed, rest_delta.clone(), a, &table)
    };
    check_grad(
        "laplacian_abs/points",
        &s.points,
        [6, 3],
        1e-3,
        2e-2,
        2e-3,
        |p| {
            let (_, posed, _) = pipeline(&net, &s, p);
            laplacian_loss_absolute(posed, &table)
        },
    );
    check_grad(
        "laplacian_dev/points",
        &s.points,
        [6, 3],
        1e-3,
        2e-2,
        2e-3,
        |p| dev_loss(&net, p),
    );
    check_net_params("laplacian_dev", &net, |n| {
        dev_loss(n, float_tensor(s.points.clone(), [6, 3], &d))
    });
    // Deviation form is zero under one rigid transform for all joints.
    let rigid =
        DAffine3::from_mat3_translation(DMat3::from_rotation_y(0.7), DVec3::new(0.1, 0.2, 0.3));
    let tr = float_tensor(transforms_to_rows(&[rigid, rigid]), [1, 2, 3, 4], &d);
    let pts = float_tensor(s.points.clone(), [6, 3], &d);
    let w = net.forward(pts.clone(), s.pose.clone());
    let posed = lbs(pts, w.clone(), tr.clone());
    let l: f32 =
        laplacian_loss_deviation(posed, rest_delta, blended_linear(w, tr), &table).into_scalar();
    assert!(l.abs() < 1e-10, "rigid deviation loss {l}");
}

/// Checks a SkinNet loss's gradients with respect to the scene's points and to the
/// network's parameters against central differences.
fn check_skin_loss_grads(
    name: &str,
    s: &Scene,
    net: &SkinNet,
    loss: &dyn Fn(&SkinNet, Tensor<2>) -> Tensor<1>,
) {
    let d = dev();
    check_grad(
        &format!("{name}/points"),
        &s.points,
        [6, 3],
        1e-3,
        2e-2,
        2e-3,
        |p| loss(net, p),
    );
    check_net_params(name, net, |n| {
        loss(n, float_tensor(s.points.clone(), [6, 3], &d))
    });
}

#[test]
fn skinning_and_part_regularizer_gradients() {
    let s = scene();
    let d = dev();
    let net = SkinNet::new(&small_mlp(false), 3, 2, 5, &d);
    let geo: Vec<f32> = (0..12).map(|i| (i % 5) as f32 * 0.1).collect();
    let pen = geodesic_penalty(&geo, 3.0, None);
    assert!((pen.iter().copied().fold(0.0f32, f32::max) - 1.0).abs() < 1e-6);
    let init: Vec<f32> = vec![
        1.0, 0.0, 0.97, 0.03, 0.5, 0.5, 0.0, 1.0, 0.2, 0.8, 0.99, 0.01,
    ];
    let part = rigid_skin_vertices(&init, 2, &[true, true, true, false, true, true], 0.95);
    assert_eq!(part, vec![0, 1, 5]);
    let pen_t = float_tensor(pen.clone(), [6, 2], &d);
    let init_t = float_tensor(init.clone(), [6, 2], &d);
    let loss = |n: &SkinNet, p: Tensor<2>| {
        let w = n.forward(p, s.pose.clone());
        skinning_regularizer(w.clone(), pen_t.clone()) + part_regularizer(w, init_t.clone(), &part)
    };
    check_skin_loss_grads("regularizers", &s, &net, &loss);
    // Value check against a host computation.
    let w = host(net.forward(float_tensor(s.points.clone(), [6, 3], &d), s.pose.clone()));
    let skin: f32 = w.iter().zip(&pen).map(|(a, b)| a * b).sum::<f32>() / 6.0;
    let prt: f32 = part
        .iter()
        .map(|&i| {
            (0..2)
                .map(|j| (w[i as usize * 2 + j] - init[i as usize * 2 + j]).powi(2))
                .sum::<f32>()
        })
        .sum::<f32>()
        / 3.0;
    let got = loss(&net, float_tensor(s.points.clone(), [6, 3], &d)).into_scalar();
    assert!(close(got, skin + prt, 1e-5, 1e-7));
}

#[test]
fn pose_response_penalty_gradients_and_value() {
    let s = scene();
    let d = dev();
    let net = SkinNet::new(&small_mlp(false), 3, 2, 5, &d);
    let poses = float_tensor(vec![0.3, -0.2, 0.5, -0.6, 0.4, 0.1], [2, 3], &d);
    let mean = float_tensor(vec![-0.15, 0.1, 0.3], [1, 3], &d);
    let loss = |n: &SkinNet, p: Tensor<2>| {
        pose_response_penalty(
            n.forward(p.clone(), poses.clone()),
            n.forward(p, mean.clone()),
        )
    };
    check_skin_loss_grads("pose_response", &s, &net, &loss);
    let pts = || float_tensor(s.points.clone(), [6, 3], &d);
    let w = host(net.forward(pts(), poses.clone()));
    let m = host(net.forward(pts(), mean.clone()));
    let want: f32 = w
        .iter()
        .enumerate()
        .map(|(k, x)| (x - m[k % 12]).powi(2))
        .sum::<f32>()
        / 12.0;
    let got = loss(&net, pts()).into_scalar();
    assert!(got > 0.0 && close(got, want, 1e-5, 1e-9), "{got} vs {want}");
    // A static field has no pose response.
    let st = SkinNet::new(&small_mlp(false), 0, 2, 5, &d);
    let z = pose_response_penalty(
        st.forward(pts(), poses.clone()),
        st.forward(pts(), mean.clone()),
    );
    assert_eq!(z.into_scalar::<f32>(), 0.0);
}

/// The fused layer's value and gradients equal the unfused graph's at `[m, i] → [m, o]`.
fn fused_matches_unfused_at(rng: &mut SeededRng, m: usize, i: usize, o: usize) {
    let d = dev();
    let x0: Vec<f32> = (0..m * i).map(|_| rng.uniform(-0.05, 0.05)).collect();
    let w0: Vec<f32> = (0..o * i).map(|_| rng.uniform(-0.5, 0.5)).collect();
    let b0: Vec<f32> = (0..o).map(|_| rng.uniform(-0.02, 0.02)).collect();
    let up: Vec<f32> = (0..m * o).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let run = |fused_op: bool| {
        let x = float_tensor(x0.clone(), [m, i], &d).require_grad();
        let w = float_tensor(w0.clone(), [o, i], &d).require_grad();
        let b = float_tensor(b0.clone(), [o], &d).require_grad();
        let y = if fused_op {
            fused::linear_softplus(x.clone(), w.clone(), b.clone(), 100.0)
        } else {
            softplus_beta(
                x.clone().matmul(w.clone().transpose()) + b.clone().unsqueeze_dim::<2>(0),
                100.0,
            )
        };
        let loss = (y.clone() * float_tensor(up.clone(), [m, o], &d)).sum();
        let g = loss.backward();
        (
            host(y),
            host(x.grad(&g).unwrap()),
            host(w.grad(&g).unwrap()),
            host(b.grad(&g).unwrap()),
        )
    };
    let (a, b) = (run(true), run(false));
    for (name, u, v) in [
        ("y", &a.0, &b.0),
        ("dx", &a.1, &b.1),
        ("dw", &a.2, &b.2),
        ("db", &a.3, &b.3),
    ] {
        for (p, q) in u.iter().zip(v.iter()) {
            assert!(
                close(*p, *q, 1e-4, 1e-6),
                "{name}: fused {p} vs unfused {q}"
            );
        }
    }
    // Without a gradient for x (the first layer's constant encoding) dw and db are the same.
    let w = float_tensor(w0.clone(), [o, i], &d).require_grad();
    let b = float_tensor(b0.clone(), [o], &d).require_grad();
    let y = fused::linear_softplus(float_tensor(x0, [m, i], &d), w.clone(), b.clone(), 100.0);
    let g = (y * float_tensor(up, [m, o], &d)).sum().backward();
    assert_eq!(host(w.grad(&g).unwrap()), a.2);
    assert_eq!(host(b.grad(&g).unwrap()), a.3);
}

/// The fused `softplus(x Wᵀ + r + b)` (with and without the linear part) against the graph:
/// values and the gradients of every input.
fn shift_matches_unfused_at(rng: &mut SeededRng, m: usize, i: usize, o: usize, linear: bool) {
    let d = dev();
    let mut draw = |n: usize, a: f32| -> Vec<f32> { (0..n).map(|_| rng.uniform(-a, a)).collect() };
    let (x0, w0, r0, b0, up) = (
        draw(m * i, 0.05),
        draw(o * i, 0.5),
        draw(m * o, 0.03),
        draw(o, 0.02),
        draw(m * o, 1.0),
    );
    let run = |fused_op: bool| {
        let x = float_tensor(x0.clone(), [m, i], &d).require_grad();
        let w = float_tensor(w0.clone(), [o, i], &d).require_grad();
        let r = float_tensor(r0.clone(), [m, o], &d).require_grad();
        let b = float_tensor(b0.clone(), [o], &d).require_grad();
        let lin = linear.then(|| (x.clone(), w.clone()));
        let y = if fused_op {
            fused::shift_softplus(lin, r.clone(), b.clone(), 100.0)
        } else {
            let z = match lin {
                Some((x, w)) => x.matmul(w.transpose()) + r.clone(),
                None => r.clone(),
            };
            softplus_beta(z + b.clone().unsqueeze_dim::<2>(0), 100.0)
        };
        let g = (y.clone() * float_tensor(up.clone(), [m, o], &d))
            .sum()
            .backward();
        let mut out = vec![
            host(y),
            host(r.grad(&g).unwrap()),
            host(b.grad(&g).unwrap()),
        ];
        if linear {
            out.push(host(x.grad(&g).unwrap()));
            out.push(host(w.grad(&g).unwrap()));
        }
        out
    };
    let (a, b) = (run(true), run(false));
    for (k, (u, v)) in a.iter().zip(&b).enumerate() {
        assert_eq!(u.len(), v.len());
        for (p, q) in u.iter().zip(v) {
            assert!(
                close(*p, *q, 1e-4, 1e-6),
                "shift (linear {linear}) output {k}: fused {p} vs unfused {q}"
            );
        }
    }
}

/// `[m, in] → [m, out]` shapes for the fused layers: one row block, several blocks with a
/// short last one, more blocks than dW lanes (17 blocks of 1024 rows in 9 lanes), and empty
/// operands.
const FUSED_SHAPES: [(usize, usize, usize); 5] = [
    (37, 9, 13),
    (1301, 70, 45),
    (17000, 3, 5),
    (0, 5, 4),
    (6, 0, 4),
];

#[test]
fn fused_shift_softplus_matches_unfused() {
    let mut rng = SeededRng::new(12);
    for (m, i, o) in FUSED_SHAPES {
        for linear in [true, false] {
            shift_matches_unfused_at(&mut rng, m, i, o, linear);
        }
    }
}

#[test]
fn fused_linear_softplus_matches_unfused() {
    let d = dev();
    assert!(fused::supports(&d));
    let mut rng = SeededRng::new(11);
    for (m, i, o) in FUSED_SHAPES {
        fused_matches_unfused_at(&mut rng, m, i, o);
    }
    let (m, i, o) = (37usize, 9usize, 13usize);
    let x0: Vec<f32> = (0..m * i).map(|_| rng.uniform(-0.05, 0.05)).collect();
    let w0: Vec<f32> = (0..o * i).map(|_| rng.uniform(-0.5, 0.5)).collect();
    let b0: Vec<f32> = (0..o).map(|_| rng.uniform(-0.02, 0.02)).collect();
    let up: Vec<f32> = (0..m * o).map(|_| rng.uniform(-1.0, 1.0)).collect();
    // And against finite differences of the fused op itself.
    check_grad(
        "fused_linear_softplus/x",
        &x0[..3 * i],
        [3, i],
        1e-4,
        2e-2,
        2e-3,
        |x| {
            let y = fused::linear_softplus(
                x,
                float_tensor(w0.clone(), [o, i], &d),
                float_tensor(b0.clone(), [o], &d),
                100.0,
            );
            (y * float_tensor(up[..3 * o].to_vec(), [3, o], &d)).sum()
        },
    );
    check_grad(
        "fused_linear_softplus/w",
        &w0,
        [o, i],
        1e-4,
        2e-2,
        2e-3,
        |w| {
            let y = fused::linear_softplus(
                float_tensor(x0.clone(), [m, i], &d),
                w,
                float_tensor(b0.clone(), [o], &d),
                100.0,
            );
            (y * float_tensor(up.clone(), [m, o], &d)).sum()
        },
    );
    // Fused and unfused networks agree.
    let (nf, nu) = (
        SkinNet::new(&small_mlp(true), 3, 2, 5, &d),
        SkinNet::new(&small_mlp(false), 3, 2, 5, &d),
    );
    let s = scene();
    let pts = float_tensor(s.points.clone(), [6, 3], &d);
    let (wf, wu) = (
        host(nf.forward(pts.clone(), s.pose.clone())),
        host(nu.forward(pts, s.pose.clone())),
    );
    for (p, q) in wf.iter().zip(&wu) {
        assert!(close(*p, *q, 1e-4, 1e-6));
    }
}

#[test]
fn fused_interpolate_l1_matches_unfused() {
    let s = scene();
    let d = dev();
    let net = SkinNet::new(&small_mlp(false), 3, 2, 5, &d);
    let samples = raster(&s, &net);
    let targets = targets_for(&samples);
    let col = colours_host();
    let uv0 = host(pipeline(&net, &s, float_tensor(s.points.clone(), [6, 3], &d)).2);
    let run = |fused_op: bool| {
        let c = float_tensor(col.clone(), [2, 6, 3], &d).require_grad();
        let uv = float_tensor(uv0.clone(), [2, 6, 2], &d).require_grad();
        let l = if fused_op {
            fused::interpolate_l1(c.clone(), uv.clone(), &samples, &targets)
        } else {
            rendering_loss(c.clone(), uv.clone(), &samples, &targets)
        };
        let v = l.clone().into_scalar();
        let g = l.backward();
        (v, host(c.grad(&g).unwrap()), host(uv.grad(&g).unwrap()))
    };
    let (a, b) = (run(true), run(false));
    assert!(close(a.0, b.0, 1e-5, 1e-6), "{} vs {}", a.0, b.0);
    for (p, q) in a.1.iter().zip(&b.1).chain(a.2.iter().zip(&b.2)) {
        assert!(close(*p, *q, 1e-4, 1e-6), "fused {p} vs unfused {q}");
    }
    check_grad(
        "fused_interpolate_l1/uv",
        &uv0,
        [2, 6, 2],
        1e-3,
        1e-2,
        1e-3,
        |uv| {
            fused::interpolate_l1(
                float_tensor(col.clone(), [2, 6, 3], &d),
                uv,
                &samples,
                &targets,
            )
        },
    );
    check_grad(
        "fused_interpolate_l1/colours",
        &col,
        [2, 6, 3],
        1e-2,
        1e-3,
        1e-4,
        |c| {
            let uv = float_tensor(uv0.clone(), [2, 6, 2], &d);
            fused::interpolate_l1(c, uv, &samples, &targets)
        },
    );
}

#[test]
fn displacement_ablation_and_appearance_nets_run() {
    let s = scene();
    let d = dev();
    let pts = float_tensor(s.points.clone(), [6, 3], &d);
    let disp = DisplacementNet::new(&small_mlp(false), 3, 7, &d);
    let no_normals = float_tensor(vec![0.0; 18], [6, 3], &d);
    let moved = disp.displaced(pts.clone(), s.pose.clone(), &no_normals);
    assert_eq!(moved.dims(), [1, 6, 3]);
    // Pose-independent and inward: every point moves against its normal, by the same
    // amount for every pose.
    let inward = DisplacementNet::with_outputs(&small_mlp(false), 0, true, 7, &d);
    let normals: Vec<f32> = (0..6)
        .flat_map(|k| {
            let a = 0.9 * k as f32;
            [a.cos(), a.sin(), 0.0]
        })
        .collect();
    let nt = float_tensor(normals.clone(), [6, 3], &d);
    let two_poses = float_tensor(vec![0.1, 0.2, 0.3, -0.5, 0.4, 0.9], [2, 3], &d);
    let off = host(inward.offsets(pts.clone(), two_poses, &nt));
    assert_eq!(off.len(), 36);
    assert_eq!(&off[..18], &off[18..]);
    for (o, n) in off[..18].chunks(3).zip(normals.chunks(3)) {
        let along = o[0] * n[0] + o[1] * n[1] + o[2] * n[2];
        let across = [
            o[0] - along * n[0],
            o[1] - along * n[1],
            o[2] - along * n[2],
        ];
        assert!(along < 0.0, "{o:?} is not inward of {n:?}");
        assert!(
            across.iter().all(|c| c.abs() < 1e-6),
            "{o:?} leaves the normal"
        );
        // A fresh inward field starts every point at the same small depth, where its
        // softplus still passes gradient.
        let start = vinecs_model::nets::INWARD_START_DEPTH;
        assert!((-along - start).abs() < 1e-7, "depth {} at start", -along);
    }
    // Its depth still has a gradient there: a step down the loss `depth` moves it.
    let depth_grad = {
        let net = DisplacementNet::with_outputs(&small_mlp(false), 0, true, 7, &d);
        let one_pose = float_tensor(vec![0.0; 3], [1, 3], &d);
        let nt = float_tensor(normals.clone(), [6, 3], &d);
        let depth = net
            .offsets(pts.clone(), one_pose, &nt)
            .square()
            .sum()
            .sqrt();
        let grads = depth.backward();
        host(net.mlp.output.b.val().grad(&grads).expect("bias gradient"))
    };
    assert!(depth_grad[0] > 1e-4, "depth gradient {depth_grad:?}");
    let w0 = float_tensor(vec![0.5; 12], [1, 6, 2], &d);
    assert_eq!(
        lbs_batched(moved, w0, s.transforms.clone()).dims(),
        [1, 6, 3]
    );
    let albedo = AlbedoNet::new(&small_mlp(true), 8, &d).forward(pts.clone());
    assert_eq!(albedo.dims(), [6, 3]);
    // ShadowNet is exp(MLP(PE(x̄) ⊕ θ̃_i ⊕ n ⊕ ω)): its log equals the MLP applied to rows
    // built here by hand, image-major (poses, normals and view directions differ per image
    // and point, so a swapped or misaligned input shows).
    let shadow = ShadowNet::new(&small_mlp(true), 3, 9, &d);
    let poses = vec![0.3f32, -0.2, 0.5, -0.4, 0.1, 0.2];
    let unit = |k: usize, phase: f32| {
        let (a, b) = (0.7 * k as f32 + phase, 0.3 * k as f32 - phase);
        [a.cos() * b.cos(), a.sin() * b.cos(), b.sin()]
    };
    let normals: Vec<f32> = (0..12).flat_map(|k| unit(k, 0.0)).collect();
    let views: Vec<f32> = (0..12).flat_map(|k| unit(k, 1.3)).collect();
    let run = |net: &ShadowNet| {
        let t = net.forward(
            pts.clone(),
            float_tensor(poses.clone(), [2, 3], &d),
            float_tensor(normals.clone(), [2, 6, 3], &d),
            float_tensor(views.clone(), [2, 6, 3], &d),
        );
        assert_eq!(t.dims(), [2, 6]);
        host(t)
    };
    let shade = run(&shadow);
    let mut rows = Vec::new();
    for i in 0..2 {
        for n in 0..6 {
            let x = &s.points[3 * n..3 * n + 3];
            rows.extend_from_slice(x);
            for k in 0..2 {
                let a = std::f32::consts::PI * (1 << k) as f32;
                rows.extend(x.iter().map(|c| (a * c).sin()));
                rows.extend(x.iter().map(|c| (a * c).cos()));
            }
            rows.extend_from_slice(&poses[3 * i..3 * i + 3]);
            let r = 3 * (6 * i + n);
            rows.extend_from_slice(&normals[r..r + 3]);
            rows.extend_from_slice(&views[r..r + 3]);
        }
    }
    let width = positional_encoding_width(2) + 3 + 6;
    assert_eq!(rows.len(), 12 * width);
    let logits = host(shadow.mlp.forward(float_tensor(rows, [12, width], &d)));
    for (k, (&got, &s)) in shade.iter().zip(&logits).enumerate() {
        assert!(close(got, s.exp(), 1e-5, 1e-7), "{k}: {got} vs exp({s})");
    }
    assert!(shade[..6] != shade[6..], "the two images' inputs differ");
    // A known value: with the output layer's gains zero the MLP is its bias b, so the
    // multiplier is exp(b) at every point of every image.
    let mut flat = shadow.clone();
    flat.mlp.output.g = Param::from_tensor(Tensor::zeros([1], &d));
    flat.mlp.output.b = Param::from_tensor(float_tensor(vec![-0.7], [1], &d));
    for v in run(&flat) {
        assert!(close(v, (-0.7f32).exp(), 1e-6, 0.0), "{v}");
    }
}

#[test]
fn gemm_benchmark_reports_the_dispatched_kernel_and_a_rate() {
    let stats = vinecs_model::bench::gemm_benchmark([300, 64, 48], 3);
    assert_eq!(stats.shape, [300, 64, 48]);
    assert_eq!(stats.kernel, vinecs_model::fused::gemm_simd_level());
    // Built with `x86-v4`, an AVX-512 CPU gets gemm's AVX-512 kernels; without it, never.
    #[cfg(target_arch = "x86_64")]
    {
        let avx512 = std::arch::is_x86_feature_detected!("avx512f");
        let built = cfg!(feature = "x86-v4");
        assert_eq!(stats.kernel == "avx512f", avx512 && built, "{stats:?}");
        if !(avx512 && built) && std::arch::is_x86_feature_detected!("fma") {
            assert_eq!(stats.kernel, "fma");
        }
    }
    assert_eq!(stats.threads, rayon::current_num_threads());
    assert!(
        stats.median_ms.is_finite() && stats.median_ms > 0.0,
        "{stats:?}"
    );
    let flops = 2.0 * 300.0 * 64.0 * 48.0;
    assert!((stats.gflops - flops / (stats.median_ms * 1e6)).abs() < 1e-9 * stats.gflops);
}

#[test]
fn train_step_benchmark_runs_small() {
    let cfg = vinecs_model::bench::TrainStepConfig {
        hidden: vec![16, 16, 8, 16, 16],
        views: 2,
        pixel_samples: 200,
        warmup: 1,
        iterations: 2,
        ..vinecs_model::bench::TrainStepConfig::standard(200)
    };
    let stats = vinecs_model::bench::train_step_benchmark(&cfg, &dev());
    // Through JSON, as the CLI writes it: the same record back, every field sane.
    let json = serde_json::to_string(&stats).unwrap();
    let back: vinecs_model::bench::TrainStepStats = serde_json::from_str(&json).unwrap();
    assert_eq!(back, stats);
    assert_eq!(back.config, cfg);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let ms = |k: &str| {
        let x = v[k].as_f64().unwrap_or_else(|| panic!("{k}: {v:#}"));
        assert!(x.is_finite() && x > 0.0, "{k} = {x}");
        x
    };
    let (min, median, max) = (ms("min_ms"), ms("median_ms"), ms("max_ms"));
    assert!(min <= median && median <= max, "{min} {median} {max}");
    let phases: Vec<&str> = stats.phases_ms.keys().map(String::as_str).collect();
    assert_eq!(
        phases,
        [
            "backward",
            "laplacian",
            "lbs_projection",
            "network",
            "optimizer",
            "render_loss"
        ]
    );
    for (k, &p) in &stats.phases_ms {
        // Each phase is part of an iteration: no longer than the slowest one.
        assert!(
            p.is_finite() && (0.0..=max).contains(&p),
            "{k} = {p} (max {max})"
        );
    }
    // Each phase's median is at most its slowest instance; those add up to at most the
    // timed iterations' total.
    let sum: f64 = stats.phases_ms.values().sum();
    let bound = cfg.iterations as f64 * max;
    assert!(sum <= bound * (1.0 + 1e-9), "phases {sum} ms > {bound} ms");
    // SkinNet's GEMMs: 79 inputs, 16-16-(8 after the skip concatenation)-16-16, 24 joints,
    // N = 200, 4 poses; forward and two backward GEMMs, 2 flops a multiply-add.
    let macs = 79 * 16 + 16 * 16 + (16 + 79) * 8 + 8 * 16 + 16 * 16 + 16 * 24;
    let gflop = (macs * 200 * 4) as f64 * 6.0 / 1e9;
    assert!(
        (stats.matmul_gflop - gflop).abs() < 1e-12,
        "{}",
        stats.matmul_gflop
    );
    // What the fused path runs: the encoding's 39 columns of the first and skip layers once
    // for all poses (forward and dW), and per pose the hidden and output products (forward,
    // dW and dX; the first layer's pose columns are a per-pose bias).
    let shared = 39 * (16 + 8);
    let per_pose = 16 * 16 + 16 * 8 + 8 * 16 + 16 * 16 + 16 * 24;
    let executed = ((2 * shared + 3 * per_pose * 4) * 200) as f64 * 2.0 / 1e9;
    assert!(
        (stats.executed_gflop - executed).abs() < 1e-12,
        "{}",
        stats.executed_gflop
    );
    assert!(stats.executed_gflop < stats.matmul_gflop);
    assert_eq!(stats.threads, rayon::current_num_threads());
    // The loss is an L1 rendering loss plus a Laplacian: finite and positive.
    for l in [stats.loss_first, stats.loss_last] {
        assert!(l.is_finite() && l > 0.0, "{l}");
    }
}

#[test]
fn a_sliver_sample_outweighs_every_other_and_image_targets_drop_it() {
    use vinecs_capture::image::Image;
    use vinecs_model::config::SilhouetteTarget;
    use vinecs_model::data::{GtView, image_targets, smallest_height};
    use vinecs_model::nets::SeededRng;
    assert!(close(
        smallest_height([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]]),
        2.4,
        1e-6,
        0.0
    ));
    assert_eq!(smallest_height([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]), 0.0);
    assert_eq!(smallest_height([[1.0, 1.0]; 3]), 0.0);
    let d = dev();
    // Corners in pixels: a sliver 0.004 px high across the centres of row 5, and an
    // ordinary triangle below it.
    let corners: [[f64; 2]; 6] = [
        [2.0, 5.498],
        [12.0, 5.498],
        [7.0, 5.502],
        [3.0, 7.0],
        [12.0, 7.0],
        [7.5, 10.0],
    ];
    let triangles = [[0u32, 1, 2], [3, 4, 5]];
    let cam = Camera::look_at(
        "c",
        16,
        12,
        1.0,
        DVec3::new(0.0, 0.0, 3.0),
        DVec3::ZERO,
        DVec3::Y,
    );
    let positions: Vec<[f32; 3]> = corners
        .iter()
        .map(|c| cam.unproject(c[0], c[1], 2.0).as_vec3().to_array())
        .collect();
    let mask = Image::from_fn(16, 12, |x, y| (1..15).contains(&x) && (1..11).contains(&y));
    let rgb = Image::from_fn(16, 12, |_, _| [0.5f32; 3]);
    let gt = GtView::new(&mask, &rgb, 1.0, SilhouetteTarget::PixelCentres, 0.0);
    let targets = |min_height: f32| {
        let mut rng = SeededRng::new(3);
        image_targets(
            &cam, &positions, &triangles, &gt, 100, 8.0, 1000, min_height, true, &mut rng,
        )
        .samples
    };
    let all = targets(0.0);
    let kept = targets(0.05);
    let on_sliver = |s: &&([f32; 2], [u32; 3])| s.1 == triangles[0];
    assert!(all.iter().filter(on_sliver).count() >= 3, "{all:?}");
    assert_eq!(kept.iter().filter(on_sliver).count(), 0);
    let ordinary: Vec<_> = all.iter().filter(|s| !on_sliver(s)).cloned().collect();
    assert!(ordinary.len() >= 5);
    assert_eq!(kept, ordinary, "every other sample stays");
    // Why: one sliver sample's gradient on the projected corners is hundreds of times an
    // ordinary sample's (it grows as one over the height).
    let uv0: Vec<f32> = corners
        .iter()
        .flat_map(|c| [c[0] as f32, c[1] as f32])
        .collect();
    let colours = float_tensor(
        (0..6).flat_map(|v| [v as f32 / 5.0, 0.5, 0.2]).collect(),
        [1, 6, 3],
        &d,
    );
    let grad_norm = |sample: &([f32; 2], [u32; 3])| {
        let samples = PixelSamples {
            image: vec![0],
            centre: vec![sample.0],
            triangle: vec![sample.1],
        };
        let uv = float_tensor(uv0.clone(), [1, 6, 2], &d).require_grad();
        let loss = rendering_loss(colours.clone(), uv.clone(), &samples, &[[0.0; 3]]);
        let g = host(uv.grad(&loss.backward()).expect("gradient"));
        g.iter().map(|x| x * x).sum::<f32>().sqrt()
    };
    let sliver = all
        .iter()
        .filter(on_sliver)
        .map(grad_norm)
        .fold(0.0f32, f32::max);
    let usual = ordinary.iter().map(grad_norm).fold(0.0f32, f32::max);
    assert!(
        sliver > 100.0 * usual,
        "sliver {sliver} vs ordinary {usual}"
    );
}
