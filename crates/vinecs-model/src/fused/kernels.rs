//! The fused ops' plain-slice kernels: SIMD softplus and its slope, the row-blocked GEMM
//! passes of the fused layer (forward fill and backward), and the interpolation loss with
//! its gradients. No burn types: the callers in `glue` and `autodiff` hand in slices.

use super::GatherPlan;
use rayon::prelude::*;

/// `c₀ xⁿ⁻¹ + … + cₙ₋₁` by Horner's rule with fused multiply-adds (one instruction each in
/// the FMA-enabled kernels below, and a shorter dependency chain than multiply then add).
#[inline(always)]
pub(super) fn horner<const N: usize>(x: f32, c: [f32; N]) -> f32 {
    c[1..].iter().fold(c[0], |acc, &ci| acc.mul_add(x, ci))
}

/// `exp(x)` for `x ∈ [-30, 0]` (Cephes `expf`: range reduction and a degree-6 polynomial,
/// about 1 ulp), written branch-free so that it vectorizes.
#[inline(always)]
pub(super) fn exp_neg(x: f32) -> f32 {
    let n = x.mul_add(std::f32::consts::LOG2_E, 0.5).floor();
    let r = n.mul_add(2.121_944_4e-4, n.mul_add(-0.693_359_4, x));
    let p = horner(
        r,
        [
            1.987_569_1e-4,
            1.398_199_9e-3,
            8.333_452e-3,
            4.166_579_6e-2,
            1.666_666_5e-1,
            5.000_000_1e-1,
        ],
    );
    let p = p.mul_add(r * r, r) + 1.0;
    // 2ⁿ from the float's own bits: adding 2²³ + 127 leaves `n + 127` in the low mantissa
    // bits, and shifting them into the exponent field needs no float-to-int conversion,
    // whose saturating `as i32` would not vectorize.
    p * f32::from_bits((n + 8_388_735.0).to_bits() << 23)
}

/// `ln(u)` for `u ∈ [1, 2]` (Cephes `logf` polynomial), branch-free.
#[inline(always)]
pub(super) fn ln_1_2(u: f32) -> f32 {
    let big = u > std::f32::consts::SQRT_2;
    let m = if big { 0.5 * u } else { u };
    let k = if big { std::f32::consts::LN_2 } else { 0.0 };
    let f = m - 1.0;
    let z = f * f;
    let p = horner(
        f,
        [
            7.037_683_6e-2,
            -1.151_461e-1,
            1.167_699_9e-1,
            -1.242_014_1e-1,
            1.424_932_3e-1,
            -1.666_805_8e-1,
            2.000_071_4e-1,
            -2.499_999_4e-1,
            3.333_333_1e-1,
        ],
    ) * f
        * z;
    (-0.5f32).mul_add(z, f) + p + k
}

/// `softplus_β(z + b)` in place on rows of width `b.len()`:
/// `max(z, 0) + ln(1 + exp(−min(β|z|, 30))) / β`.
#[inline(always)]
pub(super) fn softplus_rows(y: &mut [f32], bias: &[f32], beta: f32) {
    let inv = 1.0 / beta;
    for row in y.chunks_exact_mut(bias.len()) {
        for (v, &bb) in row.iter_mut().zip(bias) {
            let z = *v + bb;
            let t = (beta * z.abs()).min(30.0);
            *v = z.max(0.0) + ln_1_2(1.0 + exp_neg(-t)) * inv;
        }
    }
}

/// `g ← g · σ(β z)` with `σ(β z) = 1 − exp(−β y)` from the softplus output `y`.
#[inline(always)]
pub(super) fn slope_rows(g: &mut [f32], y: &[f32], beta: f32) {
    for (gv, &yy) in g.iter_mut().zip(y) {
        let s = (beta * yy).min(30.0);
        let small = s - 0.5 * s * s;
        let big = 1.0 - exp_neg(-s);
        *gv *= if s < 1e-3 { small } else { big };
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,fma")]
pub(super) fn softplus_rows_avx512(y: &mut [f32], bias: &[f32], beta: f32) {
    softplus_rows(y, bias, beta)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) fn softplus_rows_avx2(y: &mut [f32], bias: &[f32], beta: f32) {
    softplus_rows(y, bias, beta)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,fma")]
pub(super) fn slope_rows_avx512(g: &mut [f32], y: &[f32], beta: f32) {
    slope_rows(g, y, beta)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) fn slope_rows_avx2(g: &mut [f32], y: &[f32], beta: f32) {
    slope_rows(g, y, beta)
}

/// Which SIMD level the fused softplus kernels use on this CPU (`avx512`, `avx2` or `baseline`).
pub fn softplus_simd_level() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("fma")
        {
            return "avx512";
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return "avx2";
        }
    }
    "baseline"
}

/// Which GEMM micro-kernels `gemm` dispatches to on this CPU: `avx512f` (only when built with
/// the `x86-v4` feature), `fma` (AVX2 + FMA) or `scalar`. Mirrors `gemm-common`'s own
/// run-time choice, which the fused layers and burn-flex's matmul share.
pub fn gemm_simd_level() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        #[cfg(feature = "x86-v4")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512f";
        }
        if std::arch::is_x86_feature_detected!("fma") {
            return "fma";
        }
    }
    "scalar"
}

pub(super) fn softplus_dispatch(y: &mut [f32], bias: &[f32], beta: f32) {
    #[cfg(target_arch = "x86_64")]
    match softplus_simd_level() {
        // SAFETY: the CPU features were detected at run time.
        "avx512" => return unsafe { softplus_rows_avx512(y, bias, beta) },
        "avx2" => return unsafe { softplus_rows_avx2(y, bias, beta) },
        _ => {}
    }
    softplus_rows(y, bias, beta)
}

pub(super) fn slope_dispatch(g: &mut [f32], y: &[f32], beta: f32) {
    #[cfg(target_arch = "x86_64")]
    match softplus_simd_level() {
        // SAFETY: the CPU features were detected at run time.
        "avx512" => return unsafe { slope_rows_avx512(g, y, beta) },
        "avx2" => return unsafe { slope_rows_avx2(g, y, beta) },
        _ => {}
    }
    slope_rows(g, y, beta)
}

/// Rows per block of the fused layer over `m` rows: about eight blocks (both cores busy, also
/// at N = 2500), at most 1024 rows so that a block's `[rows, 256]` output stays in L2 between
/// its GEMM and its softplus (or slope). A function of `m` alone, so that results do not
/// depend on the thread count.
pub(super) fn block_rows(m: usize) -> usize {
    m.div_ceil(8).next_multiple_of(16).clamp(64, 1024)
}

/// A row-major `[rows, cols]` operand: element `(i, j)` at `ptr[i·rs + j·cs]`.
#[derive(Clone, Copy)]
pub(super) struct Operand {
    ptr: *const f32,
    rs: isize,
    cs: isize,
}

// SAFETY: an `Operand` only reads, from a slice that outlives the GEMM calls using it.
unsafe impl Send for Operand {}
unsafe impl Sync for Operand {}

impl Operand {
    pub(super) fn rows(data: &[f32], cols: usize) -> Self {
        Operand {
            ptr: data.as_ptr(),
            rs: cols as isize,
            cs: 1,
        }
    }

    /// The transpose of a row-major `[rows, cols]` matrix.
    pub(super) fn transposed(data: &[f32], cols: usize) -> Self {
        Operand {
            ptr: data.as_ptr(),
            rs: 1,
            cs: cols as isize,
        }
    }

    pub(super) fn offset_rows(self, rows: usize) -> Self {
        Operand {
            // SAFETY (of the callers): `rows` lies inside the operand.
            ptr: self.ptr.wrapping_offset(rows as isize * self.rs),
            ..self
        }
    }
}

/// `dst = lhs · rhs` (or `dst += lhs · rhs` when `accumulate`) for `lhs [m, k]`, `rhs [k, n]`
/// into the row-major `dst [m, n]`.
///
/// # Safety
/// `dst` must be valid for `m·n` writes (and initialized when `accumulate`) and the operands
/// for reads of their `[m, k]` and `[k, n]` elements.
pub(super) unsafe fn gemm_into(
    [m, n, k]: [usize; 3],
    dst: *mut f32,
    accumulate: bool,
    lhs: Operand,
    rhs: Operand,
    parallelism: gemm::Parallelism,
) {
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst,
            1,
            n as isize,
            accumulate,
            lhs.ptr,
            lhs.cs,
            lhs.rs,
            rhs.ptr,
            rhs.cs,
            rhs.rs,
            if accumulate { 1.0 } else { 0.0 },
            1.0,
            false,
            false,
            false,
            parallelism,
        )
    }
}

/// `[m, n]` floats produced block by block: `fill(first_row, block)` writes every element of
/// its `[rows, n]` block (handed over uninitialized), blocks in parallel.
pub(super) fn par_fill_rows(
    m: usize,
    n: usize,
    fill: impl Fn(usize, *mut f32, usize) + Sync,
) -> Vec<f32> {
    let rows = block_rows(m);
    let mut out: Vec<f32> = Vec::with_capacity(m * n);
    out.spare_capacity_mut()[..m * n]
        .par_chunks_mut(rows * n)
        .enumerate()
        .for_each(|(blk, chunk)| fill(blk * rows, chunk.as_mut_ptr().cast(), chunk.len() / n));
    // SAFETY: every block was written by `fill`.
    unsafe { out.set_len(m * n) };
    out
}

/// The mutable `[rows, n]` block at `ptr` after `fill` wrote it.
///
/// # Safety
/// `ptr` must be an initialized block of `len` floats owned by the caller alone.
pub(super) unsafe fn block_mut<'a>(ptr: *mut f32, len: usize) -> &'a mut [f32] {
    unsafe { std::slice::from_raw_parts_mut(ptr, len) }
}

/// `acc += Σ` of the consecutive `acc.len()`-long rows of `rows`, in order.
pub(super) fn add_rows_into(rows: &[f32], acc: &mut [f32]) {
    for row in rows.chunks_exact(acc.len()) {
        for (a, &v) in acc.iter_mut().zip(row) {
            *a += v;
        }
    }
}

/// The fused layer's backward from the stored output `y [m, out]`: `dZ = dY ⊙ σ(βz)` in
/// place, then `db = Σ_rows dZ` and, for a linear part `(x, w, want_dx)`, `dX = dZ W` (when
/// wanted) and `dW = dZᵀ X`. All of it runs block by block while the block's `dZ` is
/// cache-hot; the partial sums of `db` and `dW` are added in a fixed order, so the result
/// does not depend on the thread count.
pub(super) fn softplus_layer_backward(
    dy: &mut [f32],
    y: &[f32],
    linear: Option<(&[f32], &[f32], bool)>,
    [m, k, out]: [usize; 3],
    beta: f32,
) -> (Option<Vec<f32>>, Option<Vec<f32>>, Vec<f32>) {
    if m == 0 || out == 0 || (k == 0 && linear.is_some()) {
        // Empty operands (no blocks to cut): dX and dW are empty or zero, db still counts.
        let mut db = vec![0.0; out];
        if out > 0 {
            slope_dispatch(dy, y, beta);
            add_rows_into(dy, &mut db);
        }
        let (dx, dw) = match linear {
            Some((_, _, want_dx)) => (want_dx.then(|| vec![0.0; m * k]), Some(vec![0.0; out * k])),
            None => (None, None),
        };
        return (dx, dw, db);
    }
    let want_dx = linear.is_some_and(|(_, _, want)| want);
    let rows = block_rows(m);
    let blocks = m.div_ceil(rows);
    let (xo, wo) = match linear {
        Some((x, w, _)) => (Operand::rows(x, k), Operand::rows(w, k)),
        None => (Operand::rows(&[], 1), Operand::rows(&[], 1)),
    };
    let has_linear = linear.is_some();
    // dW is summed per lane of consecutive blocks (each block's `dZᵀ X` while `dZ` is hot),
    // then over the lanes in order; at most 16 lanes bound the partial sums' memory.
    let per_lane = blocks.div_ceil(blocks.min(16));
    let lanes = blocks.div_ceil(per_lane);
    let mut db_parts = vec![0.0f32; blocks * out];
    let mut dw_parts = vec![0.0f32; if has_linear { lanes * out * k } else { 0 }];
    let mut dx: Vec<f32> = Vec::with_capacity(if want_dx { m * k } else { 0 });
    {
        /// One block's slices: its gradient rows (scaled in place), outputs, and results.
        struct Block<'a> {
            first_row: usize,
            dz: &'a mut [f32],
            y: &'a [f32],
            db: &'a mut [f32],
            dx: Option<&'a mut [std::mem::MaybeUninit<f32>]>,
        }
        let mut dx_blocks =
            dx.spare_capacity_mut()[..if want_dx { m * k } else { 0 }].chunks_mut(rows * k.max(1));
        let mut work: Vec<Block> = dy
            .chunks_mut(rows * out)
            .zip(y.chunks(rows * out))
            .zip(db_parts.chunks_mut(out))
            .enumerate()
            .map(|(i, ((dz, y), db))| Block {
                first_row: i * rows,
                dz,
                y,
                db,
                dx: dx_blocks.next(),
            })
            .collect();
        let mut dw_lanes: Vec<Option<&mut [f32]>> = if has_linear {
            dw_parts.chunks_mut(out * k).map(Some).collect()
        } else {
            (0..lanes).map(|_| None).collect()
        };
        work.par_chunks_mut(per_lane)
            .zip(dw_lanes.par_iter_mut())
            .for_each(|(lane, dw_lane)| {
                for (j, blk) in lane.iter_mut().enumerate() {
                    let n_rows = blk.dz.len() / out;
                    slope_dispatch(blk.dz, blk.y, beta);
                    add_rows_into(blk.dz, blk.db);
                    if let Some(dxb) = blk.dx.as_deref_mut() {
                        // SAFETY: `dxb` holds `n_rows · k` floats, `dz` is `[n_rows, out]`,
                        // `w` is `[out, k]`.
                        unsafe {
                            gemm_into(
                                [n_rows, k, out],
                                dxb.as_mut_ptr().cast(),
                                false,
                                Operand::rows(blk.dz, out),
                                wo,
                                gemm::Parallelism::None,
                            )
                        };
                    }
                    if let Some(dwb) = dw_lane.as_deref_mut() {
                        // SAFETY: `dwb` holds `out · k` floats (written by the lane's first
                        // block, accumulated by the rest); the block's `dz` is `[n_rows, out]`
                        // and its rows of `x` are `[n_rows, k]`.
                        unsafe {
                            gemm_into(
                                [out, k, n_rows],
                                dwb.as_mut_ptr(),
                                j > 0,
                                Operand::transposed(blk.dz, out),
                                xo.offset_rows(blk.first_row),
                                gemm::Parallelism::None,
                            )
                        };
                    }
                }
            });
    }
    let dx = want_dx.then(|| {
        // SAFETY: every block of `dx` was written above.
        unsafe { dx.set_len(m * k) };
        dx
    });
    let mut db = vec![0.0f32; out];
    add_rows_into(&db_parts, &mut db);
    let dw = has_linear.then(|| {
        let mut dw = vec![0.0f32; out * k];
        add_rows_into(&dw_parts, &mut dw);
        dw
    });
    (dx, dw, db)
}

/// Per-sample barycentrics `λ` and the unnormalized areas `l`, their sum `A`.
#[inline]
pub(super) fn sample_barycentrics(
    p: &[f32],
    rows: &[u32; 3],
    q: [f32; 2],
) -> ([f32; 3], [[f32; 2]; 3], f32) {
    let d: [[f32; 2]; 3] = rows.map(|r| [p[2 * r as usize] - q[0], p[2 * r as usize + 1] - q[1]]);
    let cross = |a: [f32; 2], b: [f32; 2]| a[0] * b[1] - a[1] * b[0];
    let l = [cross(d[1], d[2]), cross(d[2], d[0]), cross(d[0], d[1])];
    let area = l[0] + l[1] + l[2];
    ([l[0] / area, l[1] / area, l[2] / area], d, area)
}

pub(super) fn interpolate_l1_value(colours: &[f32], uv: &[f32], plan: &GatherPlan) -> f32 {
    let s = plan.rows.len();
    if s == 0 {
        return 0.0;
    }
    // Fixed chunks summed in order: the same value on every run and thread count.
    let per_sample: Vec<f64> = (0..s)
        .into_par_iter()
        .with_min_len(1024)
        .map(|i| {
            let (lam, _, _) = sample_barycentrics(uv, &plan.rows[i], plan.centre[i]);
            let mut acc = 0.0f32;
            for ch in 0..3 {
                let mut v = 0.0f32;
                for k in 0..3 {
                    v += lam[k] * colours[3 * plan.rows[i][k] as usize + ch];
                }
                acc += (v - plan.target[i][ch]).abs();
            }
            acc as f64
        })
        .collect();
    let sum: f64 = per_sample.iter().sum();
    (sum / s as f64) as f32
}

/// Gradients of [`interpolate_l1_value`] scaled by `g`: (d colours, d uv).
pub(super) fn interpolate_l1_grads(
    colours: &[f32],
    uv: &[f32],
    plan: &GatherPlan,
    g: f32,
) -> (Vec<f32>, Vec<f32>) {
    let s = plan.rows.len();
    let mut dc = vec![0.0f32; colours.len()];
    let mut duv = vec![0.0f32; uv.len()];
    if s == 0 {
        return (dc, duv);
    }
    let scale = g / s as f32;
    // Per-sample contributions in parallel, then a sequential scatter.
    let contrib: Vec<([[f32; 3]; 3], [[f32; 2]; 3])> = (0..s)
        .into_par_iter()
        .with_min_len(1024)
        .map(|i| {
            let rows = &plan.rows[i];
            let (lam, d, area) = sample_barycentrics(uv, rows, plan.centre[i]);
            let mut r = [0.0f32; 3];
            for ch in 0..3 {
                let mut v = 0.0f32;
                for k in 0..3 {
                    v += lam[k] * colours[3 * rows[k] as usize + ch];
                }
                let diff = v - plan.target[i][ch];
                r[ch] = if diff > 0.0 {
                    scale
                } else if diff < 0.0 {
                    -scale
                } else {
                    0.0
                };
            }
            let mut dcol = [[0.0f32; 3]; 3];
            let mut dlam = [0.0f32; 3];
            for k in 0..3 {
                for ch in 0..3 {
                    dcol[k][ch] = lam[k] * r[ch];
                    dlam[k] += r[ch] * colours[3 * rows[k] as usize + ch];
                }
            }
            // λ_k = l_k / A with A = Σ l: dL/dl_k = (dλ_k − Σ_m dλ_m λ_m) / A.
            let mean: f32 = (0..3).map(|m| dlam[m] * lam[m]).sum();
            let dl = [0, 1, 2].map(|k| (dlam[k] - mean) / area);
            // l_k = cross(d_{k+1}, d_{k+2}); ∂cross(a,b)/∂a = (b_y, −b_x), ∂/∂b = (−a_y, a_x).
            let mut dp = [[0.0f32; 2]; 3];
            for k in 0..3 {
                let (ia, ib) = ((k + 1) % 3, (k + 2) % 3);
                let (a, b) = (d[ia], d[ib]);
                dp[ia][0] += dl[k] * b[1];
                dp[ia][1] -= dl[k] * b[0];
                dp[ib][0] -= dl[k] * a[1];
                dp[ib][1] += dl[k] * a[0];
            }
            (dcol, dp)
        })
        .collect();
    for (i, (dcol, dp)) in contrib.iter().enumerate() {
        for k in 0..3 {
            let r = plan.rows[i][k] as usize;
            for ch in 0..3 {
                dc[3 * r + ch] += dcol[k][ch];
            }
            duv[2 * r] += dp[k][0];
            duv[2 * r + 1] += dp[k][1];
        }
    }
    (dc, duv)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_and_log_kernels_match_std_over_their_ranges() {
        let mut worst_exp = 0.0f32;
        for i in 0..=30_000 {
            let x = -30.0 * i as f32 / 30_000.0;
            let rel = (exp_neg(x) - x.exp()).abs() / x.exp();
            worst_exp = worst_exp.max(rel);
        }
        assert!(worst_exp < 4e-7, "exp_neg relative error {worst_exp}");
        let mut worst_ln = 0.0f32;
        for i in 0..=10_000 {
            let u = 1.0 + i as f32 / 10_000.0;
            worst_ln = worst_ln.max((ln_1_2(u) - u.ln()).abs());
        }
        assert!(worst_ln < 2e-7, "ln_1_2 absolute error {worst_ln}");
    }

    #[test]
    fn softplus_and_slope_kernels_match_the_formulas() {
        let beta = 100.0f32;
        let z: Vec<f32> = (0..257).map(|i| (i as f32 - 128.0) * 0.003).collect();
        let bias = vec![0.01f32; z.len()];
        let mut y = z.clone();
        softplus_dispatch(&mut y, &bias, beta);
        let mut g = vec![1.0f32; z.len()];
        slope_dispatch(&mut g, &y, beta);
        for ((&z, &y), &g) in z.iter().zip(&y).zip(&g) {
            let zb = (z + 0.01) as f64;
            let want = (1.0 + (beta as f64 * zb).exp()).ln() / beta as f64;
            assert!(
                (y as f64 - want).abs() < 1e-6,
                "softplus({zb}) = {y}, want {want}"
            );
            let sigma = 1.0 / (1.0 + (-(beta as f64) * zb).exp());
            assert!(
                (g as f64 - sigma).abs() < 2e-4,
                "slope({zb}) = {g}, want {sigma}"
            );
        }
    }
}
