//! Metrics against analytic cases and an independent brute-force point-to-triangle
//! distance (Ericson's closest point on a triangle by Voronoi regions).

use glam::{DVec3, Vec3};
use vinecs_eval::metrics::TRUTH_SEED_OFFSET;
use vinecs_eval::{EvalError, EvalSettings, chamfer, evaluate_sequence, vertex_errors_cm};
use vinecs_geometry::sampling::SplitMix64;
use vinecs_geometry::shapes::{displaced, icosphere, square};
use vinecs_geometry::{Mesh, TriangleBvh, sample_surface};

/// Closest point to `p` on triangle `abc` (Ericson, Real-Time Collision Detection,
/// §5.1.5), in f64, written independently of the BVH's own routine.
fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

fn brute_distance(p: [f32; 3], mesh: &Mesh) -> f64 {
    let v = |i: u32| DVec3::from(mesh.positions[i as usize].map(f64::from));
    let p = DVec3::from(p.map(f64::from));
    mesh.triangles
        .iter()
        .map(|t| (closest_on_triangle(p, v(t[0]), v(t[1]), v(t[2])) - p).length())
        .fold(f64::INFINITY, f64::min)
}

fn brute_mean_cm(from: &Mesh, to: &Mesh, n: usize, seed: u64) -> f64 {
    let s = sample_surface(from, n, seed);
    s.iter().map(|s| brute_distance(s.point, to)).sum::<f64>() / s.len() as f64 * 100.0
}

/// A soup of random triangles inside a box of side `size`.
fn random_mesh(rng: &mut SplitMix64, triangles: usize, size: f32) -> Mesh {
    let mut positions = Vec::new();
    let mut tris = Vec::new();
    for t in 0..triangles {
        let centre = [0; 3].map(|_| (rng.next_f32() - 0.5) * size);
        for _ in 0..3 {
            positions.push([0, 1, 2].map(|k| centre[k] + (rng.next_f32() - 0.5) * 0.3 * size));
        }
        let b = 3 * t as u32;
        tris.push([b, b + 1, b + 2]);
    }
    Mesh::new(positions, tris)
}

#[test]
fn parallel_aligned_planes_are_their_distance_apart_both_ways() {
    for d in [0.01f32, 0.05, 0.3] {
        let a = square(16, 2.0, 0.0);
        let b = square(16, 2.0, d);
        let m = chamfer(&a, &b, 20_000, 3).unwrap();
        let want = d as f64 * 100.0;
        // Aligned and the same size: every point, edges included, is exactly d away.
        assert!((m.m2s_cm - want).abs() < 1e-4 * want.max(1.0), "{d}: {m:?}");
        assert!((m.s2m_cm - want).abs() < 1e-4 * want.max(1.0), "{d}: {m:?}");
        assert!((m.chamfer_cm - 2.0 * want).abs() < 2e-4 * want.max(1.0));
        assert!((m.hausdorff_cm - want).abs() < 1e-4 * want.max(1.0));
    }
}

#[test]
fn a_mesh_against_itself_scores_zero() {
    let sphere = displaced(&icosphere(3), |p| p * (1.0 + 0.1 * (3.0 * p.x).sin()));
    let m = chamfer(&sphere, &sphere, 50_000, 9).unwrap();
    // Below a micrometre (1e-4 cm), f32 rounding only.
    assert!(
        m.m2s_cm < 1e-4 && m.s2m_cm < 1e-4 && m.hausdorff_cm < 1e-3,
        "{m:?}"
    );
    let errors = vertex_errors_cm(
        &sphere,
        &TriangleBvh::new(&sphere.positions, &sphere.triangles),
    );
    assert!(
        errors.iter().all(|&e| e < 1e-5),
        "{:?}",
        errors.iter().fold(0f32, |a, &b| a.max(b))
    );
}

#[test]
fn concentric_spheres_are_the_radius_difference_apart() {
    let unit = icosphere(5);
    for e in [0.005f32, 0.02] {
        let outer = displaced(&unit, |p| p * (1.0 + e));
        let m = chamfer(&unit, &outer, 100_000, 1).unwrap();
        let want = e as f64 * 100.0;
        // Facets sit slightly inside the true sphere, scaled facets too: within 0.5 %.
        assert!((m.m2s_cm - want).abs() < 5e-3 * want, "{e}: {m:?}");
        assert!((m.s2m_cm - want).abs() < 5e-3 * want, "{e}: {m:?}");
        let mr = chamfer(&outer, &unit, 100_000, 1).unwrap();
        assert!((mr.m2s_cm - m.s2m_cm).abs() < 5e-3 * want);
    }
}

#[test]
fn seeds_repeat_and_the_spread_over_seeds_shrinks_like_one_over_root_n() {
    let a = displaced(&icosphere(4), |p| p * (1.0 + 0.05 * (4.0 * p.y).sin()));
    let b = icosphere(4);
    assert_eq!(
        chamfer(&a, &b, 5000, 4).unwrap(),
        chamfer(&a, &b, 5000, 4).unwrap()
    );
    assert_ne!(
        chamfer(&a, &b, 5000, 4).unwrap(),
        chamfer(&a, &b, 5000, 5).unwrap()
    );
    let spread = |n: usize| {
        let v: Vec<f64> = (0..40)
            .map(|s| chamfer(&a, &b, n, s).unwrap().m2s_cm)
            .collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
    };
    let (s1, s4) = (spread(1000), spread(4000));
    let ratio = s1 / s4;
    // Expected 2; 40 seeds estimate each std to about ±11 %.
    assert!(
        (1.5..2.7).contains(&ratio),
        "std {s1} vs {s4}: ratio {ratio}"
    );
}

#[test]
fn metrics_match_a_brute_force_point_to_triangle_search_on_random_meshes() {
    let mut rng = SplitMix64::new(11);
    for case in 0..6 {
        let result = random_mesh(&mut rng, 40 + 10 * case, 1.0);
        let truth = random_mesh(&mut rng, 60, 1.2);
        let (n, seed) = (3000, 100 + case as u64);
        let m = chamfer(&result, &truth, n, seed).unwrap();
        let m2s = brute_mean_cm(&result, &truth, n, seed);
        let s2m = brute_mean_cm(&truth, &result, n, seed.wrapping_add(TRUTH_SEED_OFFSET));
        assert!(
            (m.m2s_cm - m2s).abs() < 1e-4 * m2s.max(1.0),
            "case {case}: {} vs {m2s}",
            m.m2s_cm
        );
        assert!(
            (m.s2m_cm - s2m).abs() < 1e-4 * s2m.max(1.0),
            "case {case}: {} vs {s2m}",
            m.s2m_cm
        );
        // Per-vertex errors too, at arbitrary points (the vertices).
        let bvh = TriangleBvh::new(&truth.positions, &truth.triangles);
        for (p, e) in result.positions.iter().zip(vertex_errors_cm(&result, &bvh)) {
            let want = brute_distance(*p, &truth) * 100.0;
            assert!(
                (e as f64 - want).abs() < 1e-4 * want.max(1.0),
                "{e} vs {want}"
            );
        }
    }
}

#[test]
fn sequences_average_their_frames_and_refuse_bad_input() {
    let truth = icosphere(3);
    let posed: Vec<Mesh> = [0.0f32, 0.01, 0.03]
        .iter()
        .map(|&o| displaced(&truth, |p| p + Vec3::new(o, 0.0, 0.0)))
        .collect();
    let truths = vec![truth.clone(); 3];
    let settings = EvalSettings {
        samples: 8000,
        seed: 2,
    };
    let s = evaluate_sequence(&posed, &truths, &settings).unwrap();
    assert_eq!(s.frames.len(), 3);
    for (p, f) in posed.iter().zip(&s.frames) {
        assert_eq!(*f, chamfer(p, &truth, 8000, 2).unwrap());
    }
    assert!(s.frames[0].chamfer_cm < s.frames[1].chamfer_cm);
    assert!(s.frames[1].chamfer_cm < s.frames[2].chamfer_cm);
    let mean = s.frames.iter().map(|f| f.m2s_cm).sum::<f64>() / 3.0;
    assert!((s.mean.m2s_cm - mean).abs() < 1e-12);
    assert!((s.mean.chamfer_cm - s.mean.m2s_cm - s.mean.s2m_cm).abs() < 1e-12);

    assert!(matches!(
        evaluate_sequence(&posed, &truths[..2], &settings),
        Err(EvalError::Input(_))
    ));
    assert!(evaluate_sequence(&[], &[], &settings).is_err());
    let empty = Mesh::default();
    assert!(matches!(
        evaluate_sequence(&[empty], &[truth], &settings),
        Err(EvalError::EmptySurface { .. })
    ));
}
