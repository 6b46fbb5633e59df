//! Prints `train_step_benchmark` results as JSON: `train_step [N ...] [--unfused]`.

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let fused = !args.iter().any(|a| a == "--unfused");
    let mut ns: Vec<usize> = args.iter().filter_map(|a| a.parse().ok()).collect();
    if ns.is_empty() {
        ns = vec![2500, 10000];
    }
    let device = vinecs_model::default_device();
    for n in ns {
        let cfg = vinecs_model::bench::TrainStepConfig {
            fused,
            ..vinecs_model::bench::TrainStepConfig::standard(n)
        };
        let stats = vinecs_model::bench::train_step_benchmark(&cfg, &device);
        println!("{}", serde_json::to_string(&stats).expect("json"));
    }
}
