//! The evaluation benchmark `vinecs bench` calls: one test frame of a 10K-vertex
//! mesh, 100K samples each way.

use crate::metrics::{EvalSettings, Surface, chamfer_surfaces};
use glam::Vec3;
use serde_json::json;
use std::time::Instant;
use vinecs_geometry::Mesh;
use vinecs_geometry::shapes::{displaced, icosphere};

/// A person-sized (0.9 m radius) bumpy 10242-vertex sphere, and a "truth" with
/// other bumps about a centimetre away from it.
pub fn bench_meshes() -> (Mesh, Mesh) {
    let sphere = icosphere(5);
    let result = displaced(&sphere, |p| {
        p * (0.9 + 0.01 * (7.0 * p.x).sin() * (5.0 * p.y).cos())
    });
    let truth = displaced(&sphere, |p| {
        let q = p + Vec3::new(0.003, -0.002, 0.001);
        q * (0.905 + 0.012 * (6.0 * p.z).sin() * (4.0 * p.x).cos())
    });
    (result, truth)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Times evaluating one frame (`samples` per side; two BVH builds, two samplings,
/// `2 × samples` closest-point queries in Morton order) over `repeats` runs after a warm-up, and
/// each part alone. Milliseconds, medians.
pub fn bench_one_frame_with(samples: usize, repeats: usize) -> serde_json::Value {
    let (result, truth) = bench_meshes();
    let settings = EvalSettings { samples, seed: 1 };
    let repeats = repeats.max(1);
    let mut total = Vec::new();
    let mut build = Vec::new();
    let mut sample = Vec::new();
    let mut query = Vec::new();
    let mut metrics = None;
    for i in 0..=repeats {
        let t0 = Instant::now();
        let (r, g) = rayon::join(|| Surface::new(&result), || Surface::new(&truth));
        let m = chamfer_surfaces(&r, &g, &settings).expect("bench meshes have area");
        let t_total = t0.elapsed().as_secs_f64() * 1e3;
        // Parts alone, sequentially: build, sample, query.
        let t = Instant::now();
        let r2 = Surface::new(&result);
        let t_build = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let pts = r2.sample(samples, 1);
        let t_sample = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let d = crate::metrics::one_sided(&pts, g.bvh());
        let t_query = t.elapsed().as_secs_f64() * 1e3;
        std::hint::black_box(d);
        if i > 0 {
            total.push(t_total);
            build.push(t_build);
            sample.push(t_sample);
            query.push(t_query);
        }
        metrics = Some(m);
    }
    let m = metrics.expect("ran");
    json!({
        "name": "eval one frame",
        "vertices": result.vertex_count(),
        "triangles": result.triangle_count(),
        "samples_per_side": samples,
        "threads": rayon::current_num_threads(),
        "repeats": repeats,
        "total_ms": median(total),
        "parts_ms": {
            "bvh_build_one_mesh": median(build),
            "sample_one_mesh": median(sample),
            "sort_and_query_one_side": median(query),
        },
        "metrics_cm": m,
        "target_ms": 200.0,
    })
}

/// [`bench_one_frame_with`] at the target's size: 100K samples, 7 repeats.
pub fn bench_one_frame() -> serde_json::Value {
    bench_one_frame_with(crate::metrics::DEFAULT_SAMPLES, 7)
}
