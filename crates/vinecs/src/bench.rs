//! `vinecs bench`: benchmarks that write their figures as JSON (speed targets are
//! checked here, never by timed unit tests).

use crate::rigged::{MM_TO_M, read_mesh};
use anyhow::{Context, Result, bail};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vinecs_geometry::io::write_bytes_atomic;
use vinecs_geometry::{TriangleBvh, sample_surface};
use vinecs_skeleton::{pose_frames, skeletool};

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum Suite {
    /// File reading, FK + LBS of the ddc character, BVH queries.
    Foundation,
    /// The SkinNet-sized training step (vinecs_model::bench::train_step_benchmark) at each `--n`.
    TrainStep,
    /// The f32 GEMM peak: 40000×256 by 256×256 (the step's widest layer) and 4096³.
    Gemm,
    /// Template reconstruction: Chamfer against 4, 8, 12, 24 views and its time, default preset.
    Template,
    /// Evaluating one test frame: a 10K-vertex mesh, 100K samples each way.
    Eval,
    /// The paper's comparison on `--capture`: initial, static, ours, ablations (trains every row).
    Quality,
    /// Multi-resolution posing: a trained `--run`'s template subdivided `--levels` times,
    /// posed by its learned field and by the transferred initial weights, on `--capture`.
    Multires,
}

#[derive(clap::Args)]
pub struct Args {
    #[arg(value_enum)]
    suite: Suite,
    /// The shared data folder (holds ddc/ and motion/); default $VINECS_TEST_DATA or ../shared/data.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Where to write the JSON results (default `out/bench/<suite>.json`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Timed repetitions per measurement (the median is reported).
    #[arg(long, default_value_t = 7)]
    repeats: usize,
    /// train-step: point counts N (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [2500usize, 10000])]
    n: Vec<usize>,
    /// train-step: the stock burn graph instead of the fused ops.
    #[arg(long)]
    unfused: bool,
    /// train-step: the backend (cpu, wgpu, cuda); off the CPU the step runs the unfused graph.
    #[arg(long, default_value = "cpu")]
    device: vinecs_model::DeviceChoice,
    /// train-step: camera views per step (default the paper's 8).
    #[arg(long)]
    views: Option<usize>,
    /// train-step: sampled pixels per view (default the paper's 20000).
    #[arg(long)]
    pixels: Option<usize>,
    /// train-step, gemm: timed iterations per measurement (default 20; the median is reported).
    #[arg(long)]
    iterations: Option<usize>,
    /// quality, multires: the capture to compare on (multires: default the run's).
    #[arg(long, required_if_eq("suite", "quality"))]
    capture: Option<PathBuf>,
    /// multires: the trained run.
    #[arg(long, required_if_eq("suite", "multires"))]
    run: Option<PathBuf>,
    /// multires: midpoint subdivision levels (0: the template; each level × 4 triangles).
    #[arg(long, value_delimiter = ',', default_values_t = [0u32, 1, 2])]
    levels: Vec<u32>,
    /// multires: surface samples per mesh for Chamfer.
    #[arg(long, default_value_t = 20000)]
    samples: usize,
    /// quality: the folder for the rows' runs and the table (default `out/bench/quality`).
    #[arg(long)]
    runs: Option<PathBuf>,
    /// quality: only these rows (initial, static, ours, no_rendering, static_no_rendering, albedo_only, static_appearance, displacement, views=K, ours_gt_template).
    #[arg(long, value_delimiter = ',')]
    rows: Vec<String>,
    /// quality: the training preset of every trained row (cpu, medium, paper).
    #[arg(long, default_value = "cpu")]
    preset: String,
    /// quality: a TOML file whose keys override the preset for every trained row.
    #[arg(long)]
    config: Option<PathBuf>,
    /// quality: the training seed of every trained row (default: the preset's).
    #[arg(long, conflicts_with = "seeds")]
    seed: Option<u64>,
    /// quality: train every row on each of these seeds (comma-separated) into
    /// `<runs>/seed<S>/` and write their mean, spread and order check to `<runs>/quality.md`.
    #[arg(long, value_delimiter = ',')]
    seeds: Vec<u64>,
}

fn train_step(args: &Args) -> Result<serde_json::Value> {
    let device = args.device.open()?;
    let runs: Vec<_> = args
        .n
        .iter()
        .map(|&n| {
            let standard = vinecs_model::bench::TrainStepConfig::standard(n);
            let cfg = vinecs_model::bench::TrainStepConfig {
                fused: !args.unfused,
                views: args.views.unwrap_or(standard.views),
                pixel_samples: args.pixels.unwrap_or(standard.pixel_samples),
                iterations: args.iterations.unwrap_or(standard.iterations),
                ..standard
            };
            if cfg.views == 0 || cfg.pixel_samples == 0 || cfg.iterations == 0 {
                bail!(
                    "bench train-step: --views, --pixels and --iterations must be at least 1 (got {}, {}, {})",
                    cfg.views,
                    cfg.pixel_samples,
                    cfg.iterations
                );
            }
            Ok(vinecs_model::bench::train_step_benchmark(&cfg, &device))
        })
        .collect::<Result<_>>()?;
    // The floor: the step's executed matmul FLOPs at this CPU's measured GEMM rate.
    let on_cpu = vinecs_model::fused::supports(&device);
    let peak = on_cpu.then(|| vinecs_model::bench::gemm_benchmark(WIDE_GEMM, 10));
    let runs: Vec<_> = runs
        .into_iter()
        .map(|r| {
            let mut v = serde_json::to_value(&r).expect("train-step stats serialize");
            if let Some(peak) = &peak {
                let floor_ms = r.executed_gflop / peak.gflops * 1e3;
                v["floor_ms"] = json!(floor_ms);
                v["ratio_to_floor"] = json!(r.median_ms / floor_ms);
            }
            v
        })
        .collect();
    Ok(json!({
        "suite": "train-step",
        "machine": machine_description(),
        "device": vinecs_model::device::describe(&device),
        "loadavg": load_average(),
        "softplus_simd": vinecs_model::fused::softplus_simd_level(),
        "gemm_kernel": vinecs_model::fused::gemm_simd_level(),
        "gemm_peak": peak,
        "runs": runs,
    }))
}

/// The training step's widest product: 40000 rows (N = 10000 × 4 poses) of 256 by 256.
const WIDE_GEMM: [usize; 3] = [40000, 256, 256];

fn gemm_suite(args: &Args) -> serde_json::Value {
    let iterations = args.iterations.unwrap_or(20);
    json!({
        "suite": "gemm",
        "machine": machine_description(),
        "loadavg": load_average(),
        "runs": [
            vinecs_model::bench::gemm_benchmark(WIDE_GEMM, iterations),
            vinecs_model::bench::gemm_benchmark([4096, 4096, 4096], iterations.div_ceil(4)),
        ],
    })
}

/// Median wall time in milliseconds of `repeats` runs of `f`, after one warm-up run.
fn median_ms(repeats: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    f()?;
    let mut times = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        f()?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}

pub fn run(args: Args) -> Result<()> {
    let data = args
        .data
        .clone()
        .or_else(|| std::env::var_os("VINECS_TEST_DATA").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("../shared/data"));
    let (results, name) = match args.suite {
        Suite::Foundation => (foundation(&data, args.repeats)?, "foundation"),
        Suite::TrainStep => (train_step(&args)?, "train_step"),
        Suite::Gemm => (gemm_suite(&args), "gemm"),
        Suite::Template => {
            let scratch =
                std::env::temp_dir().join(format!("vinecs-bench-template-{}", std::process::id()));
            let result = crate::bench_template::template_suite(&scratch, 256);
            std::fs::remove_dir_all(&scratch).ok();
            (result?, "template")
        }
        Suite::Eval => (vinecs_eval::bench_one_frame(), "eval"),
        Suite::Quality => {
            let capture = args
                .capture
                .clone()
                .context("--capture is required for the quality suite")?;
            let runs = args
                .runs
                .clone()
                .unwrap_or_else(|| PathBuf::from("out/bench/quality"));
            (
                {
                    let training = vinecs_pipeline::TrainRequest {
                        preset: args.preset.clone(),
                        config: args.config.clone(),
                        seed: args.seed,
                        ..vinecs_pipeline::TrainRequest::default()
                    };
                    let reporter = crate::progress::CliReporter::default();
                    let mut v = if args.seeds.is_empty() {
                        vinecs_pipeline::quality(&capture, &runs, &args.rows, &training, &reporter)?
                    } else {
                        vinecs_pipeline::quality_seeds(
                            &capture,
                            &runs,
                            &args.rows,
                            &training,
                            &args.seeds,
                            &reporter,
                        )?
                    };
                    v["machine"] = serde_json::Value::String(machine_description());
                    v
                },
                "quality",
            )
        }
        Suite::Multires => {
            let run = args.run.clone().context("--run is required for multires")?;
            let capture = match args.capture.clone() {
                Some(c) => c,
                None => vinecs_pipeline::recorded_capture(&vinecs_run::RunDir::new(&run))
                    .context("--capture is required (the run records none)")?,
            };
            let rows = vinecs_pipeline::multires(
                &run,
                &capture,
                &args.levels,
                args.samples,
                &crate::progress::CliReporter::default(),
            )?;
            (
                json!({
                    "suite": "multires",
                    "machine": machine_description(),
                    "run": run.display().to_string(),
                    "capture": capture.display().to_string(),
                    "samples": args.samples,
                    "rows": rows,
                }),
                "multires",
            )
        }
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("out/bench/{name}.json")));
    write_bytes_atomic(&out, serde_json::to_string_pretty(&results)?.as_bytes())?;
    println!("{}", serde_json::to_string_pretty(&results)?);
    println!("wrote {}", out.display());
    Ok(())
}

fn foundation(data: &Path, repeats: usize) -> Result<serde_json::Value> {
    let ddc = data.join("ddc");
    if !ddc.join("ddc.character").is_file() {
        bail!(
            "{}: no ddc character here; pass --data with the shared data folder",
            ddc.display()
        );
    }
    let motion_path = ddc.join("poseAngles.motion");
    let read_motion_ms = median_ms(repeats, || {
        skeletool::read_motion(&motion_path)?;
        Ok(())
    })?;

    let ch = skeletool::read_character(&ddc.join("ddc.character"))?;
    let mut mesh = read_mesh(&ch.mesh_path)?;
    mesh.positions
        .iter_mut()
        .for_each(|p| *p = p.map(|c| c * MM_TO_M));
    let motion = skeletool::read_motion(&motion_path)?;
    let nv = mesh.vertex_count();
    let mut out = vec![[0f32; 3]; nv * motion.len()];
    let fk_lbs_ms = median_ms(repeats, || {
        pose_frames(
            &ch.skeleton,
            &motion,
            &ch.rest_pose,
            &mesh.positions,
            &ch.skin.weights,
            &mut out,
        )?;
        Ok(())
    })?;

    let bvh = TriangleBvh::new(&mesh.positions, &mesh.triangles);
    let queries: Vec<[f32; 3]> = sample_surface(&mesh, 100_000, 7)
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let d = 0.02 * ((i % 7) as f32 - 3.0);
            [s.point[0] + d, s.point[1] - d, s.point[2] + 0.5 * d]
        })
        .collect();
    let closest_ms = median_ms(repeats, || {
        let d = bvh.distances(&queries);
        anyhow::ensure!(d.iter().all(|v| v.is_finite()), "non-finite distance");
        Ok(())
    })?;
    let build_ms = median_ms(repeats, || {
        std::hint::black_box(TriangleBvh::new(&mesh.positions, &mesh.triangles));
        Ok(())
    })?;

    Ok(json!({
        "suite": "foundation",
        "threads": rayon::current_num_threads(),
        "machine": machine_description(),
        "read_pose_angles_motion_ms": { "value": read_motion_ms, "target": 50.0, "frames": motion.len(), "dofs": motion.dof_count },
        "fk_lbs_all_frames_ms": {
            "value": fk_lbs_ms, "target": 300.0,
            "frames": motion.len(), "vertices": nv,
            "vertex_transforms": nv * motion.len(),
        },
        "bvh_build_ms": { "value": build_ms, "triangles": mesh.triangle_count() },
        "bvh_100k_point_distances_ms": { "value": closest_ms, "triangles": mesh.triangle_count(), "points": queries.len() },
    }))
}

/// `/proc/loadavg` as written when the suite ran (empty where there is none), so a
/// figure taken beside other work says so.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .unwrap_or_default()
        .trim()
        .to_string()
}

/// CPU model and core count, for the benchmark record.
pub fn machine_description() -> String {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |name: &str| {
        cpuinfo
            .lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == name))
            .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
    };
    let model = field("model name").unwrap_or_else(|| "unknown CPU".into());
    // The family and model tell CPU generations apart that share a marketing name (Zen 4
    // runs AVX-512 as two 256-bit halves, Zen 5 at full width).
    let generation = match (field("cpu family"), field("model")) {
        (Some(f), Some(m)) => format!(" (family {f}, model {m})"),
        _ => String::new(),
    };
    #[cfg(target_arch = "x86_64")]
    let simd = if std::arch::is_x86_feature_detected!("avx512f") {
        ", AVX-512"
    } else if std::arch::is_x86_feature_detected!("avx2") {
        ", AVX2"
    } else {
        ""
    };
    #[cfg(not(target_arch = "x86_64"))]
    let simd = "";
    format!(
        "{model}{generation}, {} cores{simd}",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    )
}
