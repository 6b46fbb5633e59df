//! Separates what a run's pose input does on the test frames: poses the template with the
//! learned weights at each frame's own pose features (the field as trained), at the mean
//! training-frame features, and at the canonical pose's features, and writes one folder of
//! PLYs per variant for `vinecs eval --posed`.
//!
//! `pose_sensitivity <run> <capture> <out>`: writes `<out>/{own,mean,canonical,half}/frame_NNNNNN.ply`
//! (`half`: features halfway between the mean and the frame's own)
//! and prints the mean absolute weight change between the variants. Posing goes through
//! `LearnedField::pose_with_features`, so a displacement-ablation run's offsets are
//! evaluated at the same features.

use std::path::{Path, PathBuf};
use vinecs_model::LearnedField;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    let [run, capture, out] = args.as_slice() else {
        return Err("usage: pose_sensitivity <run> <capture> <out>".into());
    };
    let manifest = vinecs_capture::Manifest::read(capture)?;
    let (skeleton, motion) =
        vinecs_skeleton::read_skeleton_and_motion(&manifest.skeleton, &manifest.motion)?;
    let field = LearnedField::load(run)?;
    let template_path = field.model.template.clone();
    if template_path.is_empty() {
        return Err("model.json names no template".into());
    }
    let mesh = vinecs_geometry::read_ply(Path::new(&template_path))?;
    let features = |f: usize| -> Result<Vec<f32>, Box<dyn std::error::Error>> {
        Ok(field.features(&skeleton, motion.frame(f))?)
    };
    let train: Vec<usize> = manifest.train.frames().collect();
    let mut mean = vec![0.0f32; field.pose_dim];
    for &f in &train {
        for (m, v) in mean.iter_mut().zip(features(f)?) {
            *m += v / train.len() as f32;
        }
    }
    let canonical: Vec<f32> = field.features(&skeleton, &field.canonical_pose)?;
    let test = manifest
        .test
        .as_ref()
        .ok_or("the capture has no test frames")?;
    let mut change = [0.0f64; 2];
    for f in test.frames() {
        let pose = motion.frame(f);
        let own_features = features(f)?;
        let own = field.weights(&mesh.positions, &own_features)?;
        let half: Vec<f32> = own_features
            .iter()
            .zip(&mean)
            .map(|(o, m)| 0.5 * (o + m))
            .collect();
        for (name, feats) in [
            ("own", None),
            ("mean", Some(&mean)),
            ("canonical", Some(&canonical)),
            ("half", Some(&half)),
        ] {
            let w = match feats {
                None => own.clone(),
                Some(x) => field.weights(&mesh.positions, x)?,
            };
            if let Some(k) = ["mean", "canonical"].iter().position(|n| *n == name) {
                let d: f64 = w.iter().zip(&own).map(|(a, b)| (a - b).abs() as f64).sum();
                change[k] += d / mesh.positions.len() as f64 / test.len() as f64;
            }
            let mut posed = mesh.clone();
            posed.positions = field.pose_with_features(
                &mesh.positions,
                &skeleton,
                pose,
                &field.canonical_pose,
                feats.unwrap_or(&own_features),
            )?;
            let dir = out.join(name);
            std::fs::create_dir_all(&dir)?;
            vinecs_geometry::write_ply(
                &dir.join(format!("frame_{f:06}.ply")),
                &posed,
                vinecs_geometry::PlyFormat::BinaryLittleEndian,
            )?;
        }
    }
    println!(
        "mean Σ_j |Δw| per vertex over {} test frames: own vs mean-train features {:.4}, own vs canonical {:.4}",
        test.len(),
        change[0],
        change[1]
    );
    Ok(())
}
