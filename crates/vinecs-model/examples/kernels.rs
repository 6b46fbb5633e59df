//! Micro-timings of the step's kernels on the CPU flex backend (matmul, softplus, fused layer).
use burn::tensor::{Tensor, TensorData};
use std::time::Instant;

fn time<F: FnMut()>(name: &str, flop: f64, mut f: F) {
    f();
    let mut v = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        f();
        v.push(t.elapsed().as_secs_f64());
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let t = v[2];
    println!("{name}: {:.1} ms, {:.1} GFLOP/s", t * 1e3, flop / t / 1e9);
}

fn main() {
    let d = burn::tensor::Device::flex();
    let (m, k, n) = (40000usize, 256usize, 256usize);
    let x: Tensor<2> = Tensor::from_data(TensorData::new(vec![0.01f32; m * k], [m, k]), &d);
    let w: Tensor<2> = Tensor::from_data(TensorData::new(vec![0.02f32; n * k], [n, k]), &d);
    let b: Tensor<1> = Tensor::zeros([n], &d);
    let fl = 2.0 * (m * k * n) as f64;
    time("matmul x·wT (transposed view)", fl, || {
        let _ = x.clone().matmul(w.clone().transpose()).into_data();
    });
    let wt = Tensor::<2>::from_data(w.clone().transpose().into_data(), &d);
    time("matmul x·wT (contiguous)", fl, || {
        let _ = x.clone().matmul(wt.clone()).into_data();
    });
    time("softplus unfused (6 ops)", 0.0, || {
        let _ = vinecs_model::nets::softplus_beta(x.clone(), 100.0).into_data();
    });
    time("fused linear+softplus fwd", fl, || {
        let _ = vinecs_model::fused::linear_softplus(x.clone(), w.clone(), b.clone(), 100.0)
            .into_data();
    });
    let da = d.clone().autodiff();
    let xa: Tensor<2> = Tensor::from_data(TensorData::new(vec![0.01f32; m * k], [m, k]), &da);
    let wa: Tensor<2> =
        Tensor::from_data(TensorData::new(vec![0.02f32; n * k], [n, k]), &da).require_grad();
    let ba: Tensor<1> = Tensor::<1>::zeros([n], &da).require_grad();
    time("fused layer fwd+bwd (autodiff)", 2.0 * fl, || {
        let y = vinecs_model::fused::linear_softplus(xa.clone(), wa.clone(), ba.clone(), 100.0);
        let _g = y.sum().backward();
    });
    time("unfused layer fwd+bwd (autodiff)", 2.0 * fl, || {
        let y = vinecs_model::nets::softplus_beta(
            xa.clone().matmul(wa.clone().transpose()) + ba.clone().unsqueeze_dim::<2>(0),
            100.0,
        );
        let _g = y.sum().backward();
    });
}
