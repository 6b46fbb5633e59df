//! Experiment: closest-point query time, random vs Morton-sorted sample order.
use std::time::Instant;
use vinecs_eval::Surface;
use vinecs_eval::bench::bench_meshes;

fn morton(p: [f32; 3], lo: [f32; 3], inv: [f32; 3]) -> u64 {
    let mut code = 0u64;
    let q = [0, 1, 2].map(|k| (((p[k] - lo[k]) * inv[k]).clamp(0.0, 1.0) * 2097151.0) as u64);
    for bit in 0..21 {
        for k in 0..3 {
            code |= ((q[k] >> bit) & 1) << (3 * bit + k);
        }
    }
    code
}

fn main() {
    let (r, t) = bench_meshes();
    let rs = Surface::new(&r);
    let ts = Surface::new(&t);
    let pts = rs.sample(100_000, 1);
    let (lo, hi) = r.bounds().unwrap();
    let inv = [0, 1, 2].map(|k| 1.0 / (hi[k] - lo[k]).max(1e-9));
    for _ in 0..3 {
        let t0 = Instant::now();
        let d: f32 = pts.iter().map(|&p| ts.bvh().distance(p)).sum();
        let a = t0.elapsed();
        let t0 = Instant::now();
        let mut s = pts.clone();
        s.sort_by_cached_key(|&p| morton(p, lo, inv));
        let sort = t0.elapsed();
        let t0 = Instant::now();
        let d2: f32 = s.iter().map(|&p| ts.bvh().distance(p)).sum();
        let b = t0.elapsed();
        println!("1 thread: random {a:?}, sort {sort:?}, sorted {b:?} ({d} {d2})");
    }
}
