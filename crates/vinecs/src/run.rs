//! `vinecs run`: the pipeline on a capture: template, rig, training, posing of the
//! test motion with the learned field, evaluation of the initial and learned weights
//! against the capture's ground truth, and the HTML report. Each stage is skipped when
//! its output exists, so an interrupted run resumes (training from its checkpoint).

use anyhow::Result;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Capture folder or its capture.toml.
    capture: PathBuf,
    /// Run folder.
    #[arg(long)]
    run: PathBuf,
    /// Start from the capture's ground-truth template (`truth_template`, else `gt/template.ply`) instead of reconstructing one.
    #[arg(long)]
    gt_template: bool,
    #[command(flatten)]
    options: StageOptions,
}

/// What `run` passes on to its stages.
#[derive(clap::Args, Default)]
pub struct StageOptions {
    /// Training: a TOML file whose keys override the preset (as `vinecs train --config`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Template: grid cells along the subject's longest side (as `vinecs template --resolution`).
    #[arg(long)]
    pub template_resolution: Option<usize>,
    /// Template: vertices after decimation (as `vinecs template --vertices`).
    #[arg(long)]
    pub template_vertices: Option<usize>,
}

pub fn run(args: Args) -> Result<()> {
    stages(&args.capture, &args.run, args.gt_template, &args.options)?;
    summary(&args.capture, &args.run)
}

pub fn words(parts: &[&str]) -> Vec<String> {
    parts.iter().map(|s| s.to_string()).collect()
}

pub fn stage(title: &str, done: bool, command: Vec<String>) -> Result<()> {
    if done {
        println!("== {title}: already done, skipped");
        return Ok(());
    }
    println!("== {title}: vinecs {}", command.join(" "));
    let t = std::time::Instant::now();
    let refs: Vec<&str> = command.iter().map(String::as_str).collect();
    crate::run_words(&refs)?;
    println!("   ({:.1} s)", t.elapsed().as_secs_f64());
    Ok(())
}

/// Template (unless `gt_template`), rig, train, pose the test frames, evaluate, report.
pub fn stages(capture: &Path, run: &Path, gt_template: bool, options: &StageOptions) -> Result<()> {
    let (c, r) = (
        capture.to_string_lossy().into_owned(),
        run.to_string_lossy().into_owned(),
    );
    if !gt_template {
        let mut template = words(&["template", &c, "--run", &r]);
        if let Some(n) = options.template_resolution {
            template.extend(words(&["--resolution", &n.to_string()]));
        }
        if let Some(n) = options.template_vertices {
            template.extend(words(&["--vertices", &n.to_string()]));
        }
        stage(
            "template",
            run.join("template/mesh.ply").is_file(),
            template,
        )?;
    }
    let mut rig = words(&["rig", &c, "--run", &r]);
    if gt_template {
        let manifest = vinecs_capture::Manifest::read(capture)?;
        rig.extend(words(&[
            "--template",
            &manifest.truth_template_path().to_string_lossy(),
        ]));
    }
    stage("rig", run.join("rig/rig.json").is_file(), rig)?;
    let mut train = words(&["train", &c, "--run", &r]);
    if run.join("train/checkpoints").is_dir() {
        train.push("--resume".into());
    } else if let Some(config) = &options.config {
        train.extend(words(&["--config", &config.to_string_lossy()]));
    }
    stage(
        "train",
        run.join("train/networks.safetensors").is_file(),
        train,
    )?;

    let manifest = vinecs_capture::Manifest::read(capture)?;
    let test = manifest
        .test
        .ok_or_else(|| anyhow::anyhow!("{}: no test frames", manifest.path.display()))?;
    let posed = run.join("posed/test");
    let motion = manifest.motion.to_string_lossy().into_owned();
    let p = posed.to_string_lossy().into_owned();
    stage(
        "pose the test motion",
        posed
            .join(format!("frame_{:06}.ply", test.end - 1))
            .is_file(),
        words(&[
            "pose",
            "--run",
            &r,
            "--motion",
            &motion,
            "--frames",
            &test.to_string(),
            "--out",
            &p,
        ]),
    )?;
    let initial = run.join("eval/initial");
    let i = initial.to_string_lossy().into_owned();
    stage(
        "evaluate the initial weights",
        initial.join("metrics.json").is_file(),
        words(&[
            "eval",
            &r,
            "--capture",
            &c,
            "--method",
            "initial-weights",
            "--out",
            &i,
        ]),
    )?;
    stage(
        "evaluate the learned field",
        run.join("eval/metrics.json").is_file(),
        words(&["eval", &r, "--capture", &c, "--posed", &p, "--error-maps"]),
    )?;
    stage("report", false, words(&["report", &r, "--capture", &c]))
}

/// Prints the test frames' Chamfer of the initial and the learned weights.
pub fn summary(capture: &Path, run: &Path) -> Result<()> {
    let manifest = vinecs_capture::Manifest::read(capture)?;
    let chamfer = |path: &Path| -> Option<f64> {
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).ok()?).ok()?;
        v.pointer("/mean/chamfer_cm")
            .and_then(serde_json::Value::as_f64)
    };
    println!();
    println!(
        "test frames {}: Chamfer against the ground truth (cm)",
        manifest.test.map(|t| t.to_string()).unwrap_or_default()
    );
    for (name, path) in [
        (
            "initial bone-heat weights",
            run.join("eval/initial/metrics.json"),
        ),
        ("learned skinning field", run.join("eval/metrics.json")),
    ] {
        match chamfer(&path) {
            Some(v) => println!("  {name:<28} {v:.3}"),
            None => println!("  {name:<28} (see {})", path.display()),
        }
    }
    println!("report: {}", run.join("report.html").display());
    Ok(())
}
