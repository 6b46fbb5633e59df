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
}

#[derive(clap::Args)]
pub struct Args {
    #[arg(value_enum)]
    suite: Suite,
    /// The shared data folder (holds ddc/ and motion/); default $VINECS_TEST_DATA or ../shared/data.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Where to write the JSON results.
    #[arg(long, default_value = "out/bench/foundation.json")]
    out: PathBuf,
    /// Timed repetitions per measurement (the median is reported).
    #[arg(long, default_value_t = 7)]
    repeats: usize,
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
    let results = match args.suite {
        Suite::Foundation => foundation(&data, args.repeats)?,
    };
    write_bytes_atomic(
        &args.out,
        serde_json::to_string_pretty(&results)?.as_bytes(),
    )?;
    println!("{}", serde_json::to_string_pretty(&results)?);
    println!("wrote {}", args.out.display());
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

/// CPU model and core count, for the benchmark record.
pub fn machine_description() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .context("no /proc/cpuinfo")
        .unwrap_or_else(|_| "unknown CPU".into());
    format!(
        "{model}, {} cores",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    )
}
