//! glTF 2.0 export of a rigged character: mesh (normals, vertex colours or UVs and an
//! embedded texture), the DOF skeleton as a node hierarchy, a skin with inverse bind
//! matrices of the canonical pose, static weights (≤ 8 influences), a motion as an
//! animation, and pose-dependent corrections baked as morph targets.
//!
//! Conventions (see docs/export.md):
//! - node `j` is skeleton joint `j`; its local TRS is `T(scale·offset) · Local(param)`:
//!   a revolute joint gets `translation = scale·offset`, `rotation = quat(axis, param)`;
//!   a prismatic joint gets `translation = scale·offset + axis·param`. The node
//!   hierarchy's world matrices are exactly `Skeleton::global_transforms` (up to f32).
//! - the nodes' rest TRS is the canonical pose, so the file without animation shows the
//!   template as it is; inverse bind matrices are `G_j(canonical)^-1`, so glTF's joint
//!   matrices are vinecs' skinning transforms `S_j = G_j(θ) G_j(θ_c)^-1`.
//! - the mesh node (last node) is a scene root without a transform, as glTF requires
//!   of skinned meshes.

use crate::ExportError;
use crate::glb::{ARRAY_BUFFER, GlbBuilder};
use glam::{DAffine3, DMat3, DMat4, DQuat, DVec3};
use rayon::prelude::*;
use serde::Serialize;
use serde_json::{Value, json};
use vinecs_geometry::Mesh;
use vinecs_skeleton::{JointKind, Motion, Skeleton, SkinWeights};

/// glTF's limit used here: two sets of four influences.
pub const MAX_INFLUENCES: usize = 8;
/// Frame time when a motion does not say (25 fps).
pub const DEFAULT_FRAME_TIME: f64 = 1.0 / 25.0;

/// A rigged character in its canonical pose.
#[derive(Clone, Copy)]
pub struct CharacterRef<'a> {
    /// Template mesh in the canonical pose, metres; colours sRGB.
    pub mesh: &'a Mesh,
    pub skeleton: &'a Skeleton,
    /// Static (canonical-pose) weights, one row per mesh vertex.
    pub weights: &'a SkinWeights,
    /// The pose the template is in.
    pub canonical_pose: &'a [f64],
}

/// Interpolation of the morph weights between sampled frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize)]
pub enum MorphInterpolation {
    /// Hold frame k's correction until the next sampled frame.
    Step,
    /// Blend the corrections of neighbouring sampled frames.
    #[default]
    Linear,
}

/// Pose-dependent results to bake as morph targets: for each sampled motion frame, the
/// posed positions of every template vertex (e.g. from the learned skinning field).
pub struct MorphBake<'a> {
    /// Motion frame indices (strictly increasing), one morph target each.
    pub frames: Vec<usize>,
    /// Posed positions per sampled frame (`frames.len()` entries of `vertex_count`).
    pub positions: &'a [Vec<[f32; 3]>],
    pub interpolation: MorphInterpolation,
}

/// What to put in the file besides the rigged mesh.
#[derive(Default)]
pub struct GlbOptions<'a> {
    /// Name of the mesh / scene.
    pub name: String,
    /// A motion on the character's skeleton, exported as an animation.
    pub motion: Option<&'a Motion>,
    /// Seconds per frame (default: the motion's, else 1/25 s).
    pub frame_time: Option<f64>,
    /// Pose-dependent morph targets (needs `motion`).
    pub morphs: Option<MorphBake<'a>>,
    /// Leave the texture out even when the mesh has one.
    pub no_texture: bool,
}

/// Figures of an export.
#[derive(Clone, Debug, Default, Serialize)]
pub struct GlbSummary {
    pub vertices: usize,
    /// Vertices after splitting at UV seams.
    pub exported_vertices: usize,
    pub triangles: usize,
    pub joints: usize,
    pub skinned_joints: usize,
    /// Most influences of any vertex before limiting to 8.
    pub max_influences: usize,
    /// Vertices that lost influences to the limit of 8.
    pub truncated_vertices: usize,
    /// Vertices without weights, bound to the root joint.
    pub unweighted_vertices: usize,
    pub animation_frames: usize,
    pub animated_joints: usize,
    pub morph_targets: usize,
    /// Vertices whose blended skinning matrix was singular at some sampled frame (delta 0).
    pub singular_morph_vertices: usize,
    pub attributes: Vec<String>,
    pub texture: Option<String>,
    pub bytes: usize,
}

/// A mesh with vertices split at UV seams: glTF wants per-vertex attributes.
#[derive(Clone, Debug, PartialEq)]
pub struct SplitMesh {
    /// The original vertex of every exported vertex.
    pub source: Vec<u32>,
    /// Triangles on the exported vertices.
    pub triangles: Vec<[u32; 3]>,
    /// Per-exported-vertex UVs (as in the mesh: v up), when the mesh has UVs.
    pub uvs: Option<Vec<[f32; 2]>>,
}

/// Splits vertices where corners of one vertex use different UV indices; without UVs
/// the mesh is kept as it is.
pub fn split_uv_seams(mesh: &Mesh) -> SplitMesh {
    let Some(tc) = mesh
        .uvs
        .as_ref()
        .filter(|t| t.triangles.len() == mesh.triangles.len())
    else {
        return SplitMesh {
            source: (0..mesh.vertex_count() as u32).collect(),
            triangles: mesh.triangles.clone(),
            uvs: None,
        };
    };
    let mut map = std::collections::HashMap::new();
    let mut source = Vec::new();
    let mut uvs = Vec::new();
    let triangles = mesh
        .triangles
        .iter()
        .zip(&tc.triangles)
        .map(|(t, ut)| {
            std::array::from_fn(|k| {
                let key = (t[k], ut[k]);
                *map.entry(key).or_insert_with(|| {
                    source.push(t[k]);
                    uvs.push(tc.coords.get(ut[k] as usize).copied().unwrap_or([0.0; 2]));
                    (source.len() - 1) as u32
                })
            })
        })
        .collect();
    SplitMesh {
        source,
        triangles,
        uvs: Some(uvs),
    }
}

/// The weights as exported: each vertex's largest `max` influences, renormalized so
/// they sum to 1 in f32 (the residual goes to the largest); a vertex without weights
/// gets weight 1 on `fallback_joint`. Returns the weights, the number of truncated
/// vertices and the number of unweighted ones.
pub fn limit_influences(
    weights: &SkinWeights,
    max: usize,
    fallback_joint: u32,
) -> (SkinWeights, usize, usize) {
    let mut truncated = 0;
    let mut empty = 0;
    let lists: Vec<Vec<(u32, f32)>> = (0..weights.vertex_count())
        .map(|v| {
            let (js, ws) = weights.influences(v);
            let mut l: Vec<(u32, f32)> = js
                .iter()
                .zip(ws)
                .filter(|(_, w)| **w > 0.0 && w.is_finite())
                .map(|(&j, &w)| (j, w))
                .collect();
            // Merge duplicate joints.
            l.sort_by_key(|e| e.0);
            l.dedup_by(|a, b| {
                if a.0 == b.0 {
                    b.1 += a.1;
                    true
                } else {
                    false
                }
            });
            l.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            if l.len() > max {
                truncated += 1;
                l.truncate(max);
            }
            if l.is_empty() {
                empty += 1;
                return vec![(fallback_joint, 1.0)];
            }
            let sum: f64 = l.iter().map(|e| e.1 as f64).sum();
            for e in &mut l {
                e.1 = (e.1 as f64 / sum) as f32;
            }
            let s32: f32 = l.iter().map(|e| e.1).sum();
            l[0].1 += 1.0 - s32;
            l
        })
        .collect();
    (SkinWeights::from_lists(&lists), truncated, empty)
}

/// Canonical-space morph deltas for one frame: `δ_i = (Σ_j w_ij S_j)^-1 x_i − x̄_i`,
/// so that static LBS of `x̄ + δ` with the same weights gives `x`. Returns the deltas
/// and the vertices whose blended matrix was singular (their delta is 0).
pub fn morph_deltas(
    rest: &[[f32; 3]],
    weights: &SkinWeights,
    transforms: &[DAffine3],
    posed: &[[f32; 3]],
) -> (Vec<[f32; 3]>, Vec<usize>) {
    let out: Vec<Option<[f32; 3]>> = (0..rest.len())
        .into_par_iter()
        .map(|v| {
            let (js, ws) = weights.influences(v);
            let mut m = DMat3::ZERO;
            let mut t = DVec3::ZERO;
            for (&j, &w) in js.iter().zip(ws) {
                let s = transforms[j as usize];
                m += s.matrix3 * w as f64;
                t += s.translation * w as f64;
            }
            if m.determinant().abs() < 1e-9 {
                return None;
            }
            let x = DVec3::from(posed[v].map(f64::from));
            let xb = DVec3::from(rest[v].map(f64::from));
            let local = m.inverse() * (x - t);
            Some((local - xb).as_vec3().to_array())
        })
        .collect();
    let singular = out
        .iter()
        .enumerate()
        .filter(|(_, d)| d.is_none())
        .map(|(i, _)| i)
        .collect();
    (
        out.into_iter().map(|d| d.unwrap_or([0.0; 3])).collect(),
        singular,
    )
}

/// Local TRS of joint `j` for parameter `param`: (translation, rotation).
pub fn joint_trs(skeleton: &Skeleton, j: usize, param: f64) -> (DVec3, DQuat) {
    let joint = &skeleton.joints[j];
    let axis = joint.axis.try_normalize().unwrap_or(DVec3::X);
    let base = joint.scale * joint.offset;
    match joint.kind {
        JointKind::Revolute => (base, DQuat::from_axis_angle(axis, param)),
        JointKind::Prismatic => (base + axis * param, DQuat::IDENTITY),
    }
}

fn f32x3(v: DVec3) -> [f32; 3] {
    v.as_vec3().to_array()
}

fn quat32(q: DQuat) -> [f32; 4] {
    let q = q.as_quat().normalize();
    [q.x, q.y, q.z, q.w]
}

fn mat4_cols(m: DMat4) -> [f32; 16] {
    m.as_mat4().to_cols_array()
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn image_mime(bytes: &[u8]) -> Option<&'static str> {
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        Some("image/png")
    } else if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        Some("image/jpeg")
    } else {
        None
    }
}

/// Builds the GLB bytes of a rigged character.
pub fn build_glb(
    ch: &CharacterRef,
    opts: &GlbOptions,
) -> Result<(Vec<u8>, GlbSummary), ExportError> {
    let mesh = ch.mesh;
    let sk = ch.skeleton;
    let nv = mesh.vertex_count();
    let nj = sk.joints.len();
    if nj == 0 {
        return Err(ExportError::Invalid("the skeleton has no joints".into()));
    }
    if ch.weights.vertex_count() != nv {
        return Err(ExportError::Invalid(format!(
            "the weights cover {} vertices but the mesh has {nv}",
            ch.weights.vertex_count()
        )));
    }
    if let Some(j) = ch.weights.max_joint().filter(|&j| j as usize >= nj) {
        return Err(ExportError::Invalid(format!(
            "the weights name joint {j} but the skeleton has {nj} joints"
        )));
    }
    mesh.validate().map_err(ExportError::Invalid)?;
    let mut summary = GlbSummary {
        vertices: nv,
        triangles: mesh.triangle_count(),
        joints: nj,
        ..Default::default()
    };
    summary.max_influences = (0..nv)
        .map(|v| ch.weights.influences(v).0.len())
        .max()
        .unwrap_or(0);
    let root = sk
        .joints
        .iter()
        .position(|j| j.parent.is_none())
        .unwrap_or(0) as u32;
    let (weights, truncated, empty) = limit_influences(ch.weights, MAX_INFLUENCES, root);
    summary.truncated_vertices = truncated;
    summary.unweighted_vertices = empty;

    // Skinned joints: those with weights, in joint order.
    let mut used = vec![false; nj];
    for &j in weights.joints() {
        used[j as usize] = true;
    }
    let skin_joints: Vec<usize> = (0..nj).filter(|&j| used[j]).collect();
    let mut slot = vec![u16::MAX; nj];
    for (s, &j) in skin_joints.iter().enumerate() {
        slot[j] = s as u16;
    }
    summary.skinned_joints = skin_joints.len();

    let split = split_uv_seams(mesh);
    let ne = split.source.len();
    summary.exported_vertices = ne;

    let mut b = GlbBuilder::default();
    let mut attributes = serde_json::Map::new();

    // Positions and normals.
    let positions: Vec<[f32; 3]> = split
        .source
        .iter()
        .map(|&s| mesh.positions[s as usize])
        .collect();
    attributes.insert(
        "POSITION".into(),
        json!(b.floats(&positions, Some(ARRAY_BUFFER), true)),
    );
    let normals_src = match &mesh.normals {
        Some(n) if n.len() == nv => n.clone(),
        _ => vinecs_geometry::normals::vertex_normals(mesh),
    };
    let normals: Vec<[f32; 3]> = split
        .source
        .iter()
        .map(|&s| {
            let n = glam::Vec3::from(normals_src[s as usize]);
            n.try_normalize().unwrap_or(glam::Vec3::Y).to_array()
        })
        .collect();
    attributes.insert(
        "NORMAL".into(),
        json!(b.floats(&normals, Some(ARRAY_BUFFER), false)),
    );

    // Texture or vertex colours (a texture wins: COLOR_0 would multiply it).
    let mut images = Vec::new();
    let texture_bytes = if opts.no_texture {
        None
    } else {
        mesh.texture.as_ref().and_then(|p| {
            let bytes = std::fs::read(p).ok()?;
            let mime = image_mime(&bytes)?;
            Some((p.clone(), bytes, mime))
        })
    };
    let textured = split.uvs.is_some() && texture_bytes.is_some();
    if let (Some(uvs), Some((path, bytes, mime))) = (&split.uvs, &texture_bytes) {
        let uv: Vec<[f32; 2]> = uvs.iter().map(|t| [t[0], 1.0 - t[1]]).collect();
        attributes.insert(
            "TEXCOORD_0".into(),
            json!(b.floats(&uv, Some(ARRAY_BUFFER), false)),
        );
        let view = b.view(bytes, None);
        images.push(json!({"bufferView": view, "mimeType": mime}));
        summary.texture = Some(path.display().to_string());
    } else if let Some(colors) = mesh.colors.as_ref().filter(|c| c.len() == nv) {
        let lin: Vec<[f32; 3]> = split
            .source
            .iter()
            .map(|&s| colors[s as usize].map(|c| srgb_to_linear(c.clamp(0.0, 1.0))))
            .collect();
        attributes.insert(
            "COLOR_0".into(),
            json!(b.floats(&lin, Some(ARRAY_BUFFER), false)),
        );
    }

    // Joints and weights.
    let sets = if weights.joints().is_empty() {
        1
    } else {
        (0..nv)
            .map(|v| weights.influences(v).0.len())
            .max()
            .unwrap_or(1)
            .div_ceil(4)
            .max(1)
    };
    for set in 0..sets {
        let mut js = Vec::with_capacity(ne);
        let mut ws = Vec::with_capacity(ne);
        for &s in &split.source {
            let (j, w) = weights.influences(s as usize);
            let mut ja = [0u16; 4];
            let mut wa = [0f32; 4];
            for k in 0..4 {
                if let (Some(&jj), Some(&ww)) = (j.get(set * 4 + k), w.get(set * 4 + k)) {
                    ja[k] = slot[jj as usize];
                    wa[k] = ww;
                }
            }
            js.push(ja);
            ws.push(wa);
        }
        attributes.insert(format!("JOINTS_{set}"), json!(b.joints(&js)));
        attributes.insert(
            format!("WEIGHTS_{set}"),
            json!(b.floats(&ws, Some(ARRAY_BUFFER), false)),
        );
    }
    let indices = b.indices(&split.triangles);
    let mut attr_names: Vec<String> = attributes.keys().cloned().collect();
    attr_names.sort();
    summary.attributes = attr_names;

    // Nodes at the canonical pose.
    let canon_params = sk.joint_parameters(ch.canonical_pose)?;
    let canon_global = sk.global_transforms(ch.canonical_pose)?;
    let mut nodes: Vec<Value> = (0..nj)
        .map(|j| {
            let (t, r) = joint_trs(sk, j, canon_params[j]);
            let mut n = json!({
                "name": sk.joints[j].name,
                "translation": f32x3(t),
                "rotation": quat32(r),
            });
            let children = sk.children(j);
            if !children.is_empty() {
                n["children"] = json!(children);
            }
            n
        })
        .collect();
    let mesh_node = nj;
    let roots: Vec<usize> = (0..nj).filter(|&j| sk.joints[j].parent.is_none()).collect();
    let ibm: Vec<[f32; 16]> = skin_joints
        .iter()
        .map(|&j| mat4_cols(DMat4::from(canon_global[j].inverse())))
        .collect();
    let ibm_acc = b.floats(&ibm, None, false);
    let mut skin = json!({"inverseBindMatrices": ibm_acc, "joints": skin_joints});
    if roots.len() == 1 {
        skin["skeleton"] = json!(roots[0]);
    }

    // Morph targets.
    let mut targets = Vec::new();
    let mut target_names = Vec::new();
    if let Some(m) = &opts.morphs {
        let motion = opts.motion.ok_or_else(|| {
            ExportError::Invalid("morph targets need the motion they were sampled from".into())
        })?;
        if m.frames.len() != m.positions.len() {
            return Err(ExportError::Invalid(format!(
                "{} morph frames but {} position sets",
                m.frames.len(),
                m.positions.len()
            )));
        }
        if m.frames.windows(2).any(|w| w[0] >= w[1]) {
            return Err(ExportError::Invalid(
                "morph frames must be strictly increasing".into(),
            ));
        }
        let mut singular = vec![false; nv];
        for (&f, pos) in m.frames.iter().zip(m.positions) {
            if f >= motion.len() {
                return Err(ExportError::Invalid(format!(
                    "morph frame {f} beyond the motion's {} frames",
                    motion.len()
                )));
            }
            if pos.len() != nv {
                return Err(ExportError::Invalid(format!(
                    "morph frame {f}: {} positions for {nv} vertices",
                    pos.len()
                )));
            }
            let s = sk.skinning_transforms(motion.frame(f), ch.canonical_pose)?;
            let (d, bad) = morph_deltas(&mesh.positions, &weights, &s, pos);
            for v in bad {
                singular[v] = true;
            }
            let de: Vec<[f32; 3]> = split.source.iter().map(|&s| d[s as usize]).collect();
            let acc = b.floats(&de, Some(ARRAY_BUFFER), true);
            targets.push(json!({"POSITION": acc}));
            target_names.push(format!("frame_{f}"));
        }
        summary.singular_morph_vertices = singular.iter().filter(|&&s| s).count();
        summary.morph_targets = targets.len();
    }

    let material = if textured {
        json!({
            "name": "template",
            "pbrMetallicRoughness": {
                "baseColorTexture": {"index": 0},
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0
            },
            "doubleSided": false
        })
    } else {
        json!({
            "name": "template",
            "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 1.0}
        })
    };
    let mut primitive = json!({
        "attributes": Value::Object(attributes),
        "indices": indices,
        "material": 0,
        "mode": 4,
    });
    let mut gmesh = json!({"name": opts.name});
    if !targets.is_empty() {
        primitive["targets"] = json!(targets);
        gmesh["weights"] = json!(vec![0.0f32; targets.len()]);
        gmesh["extras"] = json!({"targetNames": target_names});
    }
    gmesh["primitives"] = json!([primitive]);
    nodes.push(json!({"name": opts.name, "mesh": 0, "skin": 0}));

    // Animation.
    let mut animations = Vec::new();
    if let Some(motion) = opts.motion {
        if motion.dof_count != sk.dofs.len() {
            return Err(ExportError::Invalid(format!(
                "the motion has {} DOFs per frame but the skeleton has {}",
                motion.dof_count,
                sk.dofs.len()
            )));
        }
        let nf = motion.len();
        if nf > 0 {
            let dt = opts
                .frame_time
                .or(motion.frame_time)
                .filter(|t| *t > 0.0 && t.is_finite())
                .unwrap_or(DEFAULT_FRAME_TIME);
            let times: Vec<f32> = (0..nf).map(|i| (i as f64 * dt) as f32).collect();
            let time_acc = b.scalars(&times, true);
            let params: Vec<Vec<f64>> = (0..nf)
                .into_par_iter()
                .map(|f| sk.joint_parameters(motion.frame(f)))
                .collect::<Result<_, _>>()?;
            let mut driven = vec![false; nj];
            for d in &sk.dofs {
                for &(j, w) in &d.targets {
                    if w != 0.0 && j < nj {
                        driven[j] = true;
                    }
                }
            }
            let mut samplers = Vec::new();
            let mut channels = Vec::new();
            for j in (0..nj).filter(|&j| driven[j]) {
                let (out_acc, path) = match sk.joints[j].kind {
                    JointKind::Revolute => {
                        let mut prev: Option<[f32; 4]> = None;
                        let q: Vec<[f32; 4]> = params
                            .iter()
                            .map(|p| {
                                let mut q = quat32(joint_trs(sk, j, p[j]).1);
                                if let Some(pq) = prev
                                    && pq.iter().zip(&q).map(|(a, b)| a * b).sum::<f32>() < 0.0
                                {
                                    q = q.map(|c| -c);
                                }
                                prev = Some(q);
                                q
                            })
                            .collect();
                        (b.floats(&q, None, false), "rotation")
                    }
                    JointKind::Prismatic => {
                        let t: Vec<[f32; 3]> = params
                            .iter()
                            .map(|p| f32x3(joint_trs(sk, j, p[j]).0))
                            .collect();
                        (b.floats(&t, None, false), "translation")
                    }
                };
                channels.push(json!({
                    "sampler": samplers.len(),
                    "target": {"node": j, "path": path}
                }));
                samplers
                    .push(json!({"input": time_acc, "output": out_acc, "interpolation": "LINEAR"}));
            }
            summary.animation_frames = nf;
            summary.animated_joints = channels.len();
            if let Some(m) = &opts.morphs
                && !m.frames.is_empty()
            {
                let k = m.frames.len();
                let mt: Vec<f32> = m.frames.iter().map(|&f| times[f]).collect();
                let in_acc = b.scalars(&mt, true);
                let mut w = vec![0.0f32; k * k];
                for i in 0..k {
                    w[i * k + i] = 1.0;
                }
                let out_acc = b.scalars(&w, false);
                let interp = match m.interpolation {
                    MorphInterpolation::Step => "STEP",
                    MorphInterpolation::Linear => "LINEAR",
                };
                channels.push(json!({
                    "sampler": samplers.len(),
                    "target": {"node": mesh_node, "path": "weights"}
                }));
                samplers.push(json!({"input": in_acc, "output": out_acc, "interpolation": interp}));
            }
            animations.push(json!({
                "name": "motion",
                "channels": channels,
                "samplers": samplers,
            }));
        }
    }

    let mut scene_nodes = roots.clone();
    scene_nodes.push(mesh_node);
    let mut root = json!({
        "asset": {"version": "2.0", "generator": concat!("vinecs-export ", env!("CARGO_PKG_VERSION"))},
        "scene": 0,
        "scenes": [{"name": opts.name, "nodes": scene_nodes}],
        "nodes": nodes,
        "meshes": [gmesh],
        "materials": [material],
        "skins": [skin],
    });
    if !animations.is_empty() {
        root["animations"] = json!(animations);
    }
    if !images.is_empty() {
        root["images"] = json!(images);
        root["samplers"] =
            json!([{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}]);
        root["textures"] = json!([{"sampler": 0, "source": 0}]);
    }
    let bytes = b.finish(root);
    summary.bytes = bytes.len();
    Ok((bytes, summary))
}

/// Builds the GLB and writes it atomically.
pub fn write_glb(
    path: &std::path::Path,
    ch: &CharacterRef,
    opts: &GlbOptions,
) -> Result<GlbSummary, ExportError> {
    let (bytes, summary) = build_glb(ch, opts)?;
    vinecs_geometry::io::write_atomic(path, |w| w.write_all(&bytes))?;
    Ok(summary)
}

/// The morph frames for `count` targets spread evenly over `frames` motion frames
/// (first and last included).
pub fn sample_frames(frames: usize, count: usize) -> Vec<usize> {
    if frames == 0 || count == 0 {
        return Vec::new();
    }
    if count >= frames {
        return (0..frames).collect();
    }
    if count == 1 {
        return vec![0];
    }
    let mut out: Vec<usize> = (0..count)
        .map(|i| ((i as f64 * (frames - 1) as f64) / (count - 1) as f64).round() as usize)
        .collect();
    out.dedup();
    out
}
