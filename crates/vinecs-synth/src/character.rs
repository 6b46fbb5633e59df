//! The built-in procedural character, and characters from Skeletool files.
//!
//! The procedural character is a smooth union (exponential smooth-min) of
//! capsules, tapered capsules and ellipsoids, one or more per bone, meshed by
//! marching tetrahedra on a 5 mm grid, cleaned (largest component, light Taubin
//! smoothing), decimated to 60 % of the target vertex count and refined back
//! to exactly the target by splitting the longest edges (new vertices projected
//! onto the SDF), valence-improving flips and tangential relaxation, so limbs
//! and the skirt get evenly spread vertices instead of quadric-decimation slivers. Everything a synthetic
//! capture needs as ground truth comes from the same construction:
//!
//! - **skinning weights**: the blend factors of the smooth union. Vertex `v`
//!   gets `w_i ∝ exp(-d_i(v) / k)` per primitive `i` (`d_i` its signed
//!   distance, `k` the blend radius), summed per joint, weights below 1e-3
//!   dropped, at most 8 kept, renormalized. So weights are ≈1 mid-limb and
//!   blend smoothly over a few centimetres around each joint.
//! - **parsing labels** (LIP ids): from the dominant primitive and the position
//!   on it: 13 face and neck skin, 2 hair, 5 shirt (torso and short sleeves),
//!   14/15 left/right forearm and hand skin (hands count as arm skin; LIP's
//!   glove class 3 is not used), 9 pants, 18/19 left/right shoes; the skirt
//!   variant has 12 on the skirt and bare legs 16/17.
//! - **vertex colours** (sRGB in [0, 1]): skin, hair, a striped and checked
//!   shirt, denim pants, dark shoes with light soles, a tartan skirt, all with
//!   small-scale value noise (seeded) so every region has image gradients. The
//!   patterns are functions of the canonical position, so they move with the body.
//!
//! The character stands in an A-pose (arms 45° below horizontal, legs slightly
//! apart), y up, feet on y = 0, facing +z; its left side is +x. It is about
//! 1.72 m tall. The canonical pose is the zero pose.
//!
//! Skeleton: a root chain `Root_tx, Root_ty, Root_tz` (prismatic) and
//! `Root_ry, Root_rz, Root_rx` (revolute) as in Skeletool files, then a fixed
//! `Hips` joint and 18 more skinning bones (`Spine, Chest, Neck, Head`, and
//! `Left/Right` `Shoulder` (clavicle), `Arm, ForeArm, Hand, UpLeg, Leg, Foot`).
//! Each anatomical joint is a chain of zero-offset single-axis revolute joints
//! named `<Bone>_<dof>` (e.g. `LeftForeArm_flex`, `LeftForeArm_twist`), one DOF
//! per axis (`left_elbow_flex`, ...) with anatomical limits, so a Skeletool
//! bone name maps (up to its first `_`) onto the chain's last joint, which is
//! the joint the weights refer to.

use crate::{Skirt, SynthCharacter};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::path::Path;
use vinecs_geometry::isosurface::{
    ScalarGrid, largest_component, marching_tetrahedra, taubin_smooth,
};
use vinecs_geometry::sampling::SplitMix64;
use vinecs_geometry::{FileError, Mesh, MeshTopology, decimate};
use vinecs_skeleton::skeletool::Skin;
use vinecs_skeleton::{Dof, Joint, JointKind, Skeleton, SkinWeights};

/// Which procedural character to build.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Variant {
    /// Short-sleeved shirt, long pants, shoes.
    #[default]
    Default,
    /// Shirt and a flared skirt from the waist to about knee height over bare legs.
    Skirt,
}

/// Options of [`procedural_character`].
#[derive(Clone, Debug, PartialEq)]
pub struct CharacterOptions {
    /// Which character.
    pub variant: Variant,
    /// Vertex count of the template (the result is within 2 %); clamped to at least 200.
    pub target_vertices: usize,
    /// Voxel size of the meshing grid, metres (clamped to 2–20 mm).
    pub voxel_size: f32,
    /// Seed of the colour noise (geometry, weights and labels do not depend on it).
    pub seed: u64,
}

impl Default for CharacterOptions {
    fn default() -> Self {
        CharacterOptions {
            variant: Variant::Default,
            target_vertices: 2500,
            voxel_size: 0.005,
            seed: 1,
        }
    }
}

/// Why a character could not be loaded from files.
#[derive(Debug, thiserror::Error)]
pub enum CharacterError {
    /// A file was unreadable or malformed.
    #[error(transparent)]
    File(#[from] FileError),
    /// The files disagree with each other.
    #[error("{path}: {message}")]
    Inconsistent {
        /// The file at fault.
        path: String,
        /// What is wrong.
        message: String,
    },
}

/// The skinning bones of the procedural skeleton, in joint order: each maps to
/// the last joint of its chain by
/// [`vinecs_skeleton::skeletool::bone_joint`].
pub const SKINNING_BONES: [&str; 19] = [
    "Hips",
    "Spine",
    "Chest",
    "Neck",
    "Head",
    "LeftShoulder",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "RightShoulder",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
];

/// Blend radius of the smooth union and temperature of the weights, metres.
pub const BLEND_RADIUS: f32 = 0.012;

// ---------------------------------------------------------------- anatomy

/// Joint positions of the canonical (zero) pose, world metres.
struct Anatomy {
    hips: Vec3,
    spine: Vec3,
    chest: Vec3,
    neck: Vec3,
    head: Vec3,
    /// Per side (0 left = +x, 1 right).
    clavicle: [Vec3; 2],
    shoulder: [Vec3; 2],
    elbow: [Vec3; 2],
    wrist: [Vec3; 2],
    /// Unit direction of the arm, shoulder to fingertips.
    arm_dir: [Vec3; 2],
    hip: [Vec3; 2],
    knee: [Vec3; 2],
    ankle: [Vec3; 2],
}

/// Arm angle below horizontal, radians.
const ARM_DOWN: f32 = 45.0 * std::f32::consts::PI / 180.0;

impl Anatomy {
    fn new() -> Self {
        let side = |s: usize| if s == 0 { 1.0f32 } else { -1.0 };
        let arm_dir = [0, 1].map(|s| Vec3::new(side(s) * ARM_DOWN.cos(), -ARM_DOWN.sin(), 0.0));
        let clavicle = [0, 1].map(|s| Vec3::new(side(s) * 0.03, 1.39, 0.0));
        let shoulder = [0, 1].map(|s| Vec3::new(side(s) * 0.18, 1.39, -0.01));
        let elbow = [0, 1].map(|s| shoulder[s] + 0.29 * arm_dir[s]);
        let wrist = [0, 1].map(|s| elbow[s] + 0.25 * arm_dir[s]);
        Anatomy {
            hips: Vec3::new(0.0, 0.95, -0.01),
            spine: Vec3::new(0.0, 1.06, -0.02),
            chest: Vec3::new(0.0, 1.22, -0.02),
            neck: Vec3::new(0.0, 1.44, -0.015),
            head: Vec3::new(0.0, 1.54, 0.0),
            clavicle,
            shoulder,
            elbow,
            wrist,
            arm_dir,
            hip: [0, 1].map(|s| Vec3::new(side(s) * 0.09, 0.90, 0.0)),
            knee: [0, 1].map(|s| Vec3::new(side(s) * 0.105, 0.49, 0.005)),
            ankle: [0, 1].map(|s| Vec3::new(side(s) * 0.115, 0.085, -0.01)),
        }
    }
}

// ---------------------------------------------------------------- skeleton

struct SkeletonBuilder {
    joints: Vec<Joint>,
    dofs: Vec<Dof>,
}

impl SkeletonBuilder {
    fn joint(
        &mut self,
        name: &str,
        kind: JointKind,
        parent: Option<usize>,
        offset: Vec3,
        axis: Vec3,
    ) -> usize {
        self.joints.push(Joint {
            name: name.into(),
            kind,
            parent,
            offset: offset.as_dvec3(),
            axis: axis.normalize().as_dvec3(),
            scale: 1.0,
        });
        self.joints.len() - 1
    }

    /// A chain of single-axis revolute joints `<bone>_<suffix>` at `offset` from
    /// `parent`, one DOF each; returns the chain's last joint.
    fn chain(
        &mut self,
        bone: &str,
        parent: usize,
        offset: Vec3,
        axes: &[(&str, Vec3, String, (f64, f64))],
    ) -> usize {
        let mut p = parent;
        for (k, (suffix, axis, dof, limits)) in axes.iter().enumerate() {
            let off = if k == 0 { offset } else { Vec3::ZERO };
            let j = self.joint(
                &format!("{bone}_{suffix}"),
                JointKind::Revolute,
                Some(p),
                off,
                *axis,
            );
            self.dofs.push(Dof {
                name: dof.clone(),
                limits: Some(*limits),
                targets: vec![(j, 1.0)],
            });
            p = j;
        }
        p
    }
}

/// The joints the primitives and weights refer to.
#[derive(Clone, Copy, Debug)]
struct Bones {
    hips: usize,
    spine: usize,
    chest: usize,
    neck: usize,
    head: usize,
    clavicle: [usize; 2],
    arm: [usize; 2],
    forearm: [usize; 2],
    hand: [usize; 2],
    upleg: [usize; 2],
    leg: [usize; 2],
    foot: [usize; 2],
}

fn build_skeleton(a: &Anatomy) -> (Skeleton, Bones) {
    let mut b = SkeletonBuilder {
        joints: Vec::new(),
        dofs: Vec::new(),
    };
    let (x, y, z) = (Vec3::X, Vec3::Y, Vec3::Z);
    let mut parent = None;
    let root_axes = [
        ("Root_tx", JointKind::Prismatic, x, "root_tx"),
        ("Root_ty", JointKind::Prismatic, y, "root_ty"),
        ("Root_tz", JointKind::Prismatic, z, "root_tz"),
        ("Root_ry", JointKind::Revolute, y, "root_ry"),
        ("Root_rz", JointKind::Revolute, z, "root_rz"),
        ("Root_rx", JointKind::Revolute, x, "root_rx"),
    ];
    for (k, (name, kind, axis, dof)) in root_axes.into_iter().enumerate() {
        let off = if k == 0 { a.hips } else { Vec3::ZERO };
        let j = b.joint(name, kind, parent, off, axis);
        b.dofs.push(Dof {
            name: dof.into(),
            limits: None,
            targets: vec![(j, 1.0)],
        });
        parent = Some(j);
    }
    let hips = b.joint("Hips", JointKind::Revolute, parent, Vec3::ZERO, x);
    let lim = |lo: f64, hi: f64| (lo, hi);
    let s = |n: &str| n.to_string();
    let spine = b.chain(
        "Spine",
        hips,
        a.spine - a.hips,
        &[
            ("flex", x, s("spine_flex"), lim(-0.4, 0.9)),
            ("side", z, s("spine_side"), lim(-0.5, 0.5)),
            ("twist", y, s("spine_twist"), lim(-0.6, 0.6)),
        ],
    );
    let chest = b.chain(
        "Chest",
        spine,
        a.chest - a.spine,
        &[
            ("flex", x, s("chest_flex"), lim(-0.3, 0.5)),
            ("side", z, s("chest_side"), lim(-0.3, 0.3)),
            ("twist", y, s("chest_twist"), lim(-0.4, 0.4)),
        ],
    );
    let neck = b.chain(
        "Neck",
        chest,
        a.neck - a.chest,
        &[
            ("flex", x, s("neck_flex"), lim(-0.6, 0.7)),
            ("side", z, s("neck_side"), lim(-0.5, 0.5)),
            ("twist", y, s("neck_twist"), lim(-0.8, 0.8)),
        ],
    );
    let head = b.chain(
        "Head",
        neck,
        a.head - a.neck,
        &[
            ("flex", x, s("head_flex"), lim(-0.5, 0.5)),
            ("side", z, s("head_side"), lim(-0.3, 0.3)),
            ("twist", y, s("head_twist"), lim(-0.5, 0.5)),
        ],
    );
    let mut clavicle = [0; 2];
    let mut arm = [0; 2];
    let mut forearm = [0; 2];
    let mut hand = [0; 2];
    for side in 0..2 {
        let (bone, dof, sg) = if side == 0 {
            ("Left", "left", 1.0f32)
        } else {
            ("Right", "right", -1.0f32)
        };
        let d = a.arm_dir[side];
        // Axes whose positive rotation moves the limb as the DOF name says.
        let hinge = d.cross(z); // positive: forearm towards +z (flexion)
        clavicle[side] = b.chain(
            &format!("{bone}Shoulder"),
            chest,
            a.clavicle[side] - a.chest,
            &[
                (
                    "elev",
                    sg * z,
                    format!("{dof}_clavicle_elev"),
                    lim(-0.2, 0.5),
                ),
                (
                    "prot",
                    -sg * y,
                    format!("{dof}_clavicle_prot"),
                    lim(-0.4, 0.4),
                ),
            ],
        );
        arm[side] = b.chain(
            &format!("{bone}Arm"),
            clavicle[side],
            a.shoulder[side] - a.clavicle[side],
            &[
                ("abd", sg * z, format!("{dof}_shoulder_abd"), lim(-1.0, 2.3)),
                ("flex", -x, format!("{dof}_shoulder_flex"), lim(-0.8, 2.5)),
                ("twist", d, format!("{dof}_shoulder_twist"), lim(-1.2, 1.2)),
            ],
        );
        forearm[side] = b.chain(
            &format!("{bone}ForeArm"),
            arm[side],
            a.elbow[side] - a.shoulder[side],
            &[
                ("flex", hinge, format!("{dof}_elbow_flex"), lim(0.0, 2.5)),
                ("twist", d, format!("{dof}_forearm_twist"), lim(-1.4, 1.4)),
            ],
        );
        hand[side] = b.chain(
            &format!("{bone}Hand"),
            forearm[side],
            a.wrist[side] - a.elbow[side],
            &[
                ("flex", -sg * z, format!("{dof}_wrist_flex"), lim(-1.2, 1.2)),
                ("dev", hinge, format!("{dof}_wrist_dev"), lim(-0.4, 0.5)),
            ],
        );
    }
    let mut upleg = [0; 2];
    let mut leg = [0; 2];
    let mut foot = [0; 2];
    for side in 0..2 {
        let (bone, dof, sg) = if side == 0 {
            ("Left", "left", 1.0f32)
        } else {
            ("Right", "right", -1.0f32)
        };
        upleg[side] = b.chain(
            &format!("{bone}UpLeg"),
            hips,
            a.hip[side] - a.hips,
            &[
                ("flex", -x, format!("{dof}_hip_flex"), lim(-0.5, 2.0)),
                ("abd", sg * z, format!("{dof}_hip_abd"), lim(-0.5, 1.0)),
                ("twist", y, format!("{dof}_hip_twist"), lim(-0.7, 0.7)),
            ],
        );
        leg[side] = b.chain(
            &format!("{bone}Leg"),
            upleg[side],
            a.knee[side] - a.hip[side],
            &[("flex", x, format!("{dof}_knee_flex"), lim(0.0, 2.4))],
        );
        foot[side] = b.chain(
            &format!("{bone}Foot"),
            leg[side],
            a.ankle[side] - a.knee[side],
            &[
                ("flex", x, format!("{dof}_ankle_flex"), lim(-0.5, 0.8)),
                ("inv", sg * z, format!("{dof}_ankle_inv"), lim(-0.35, 0.35)),
            ],
        );
    }
    // End effectors (head top, fingertips, toe tips), as mocap skeletons have them
    // (ddc's `HeadEE`, `LeftHandEE`): they give the head, hands and feet a bone.
    let ends = [
        ("HeadEE", head, Vec3::new(0.0, 0.2, 0.0)),
        ("LeftHandEE", hand[0], 0.17 * a.arm_dir[0]),
        ("RightHandEE", hand[1], 0.17 * a.arm_dir[1]),
        ("LeftFootEE", foot[0], Vec3::new(0.0, -0.06, 0.16)),
        ("RightFootEE", foot[1], Vec3::new(0.0, -0.06, 0.16)),
    ];
    for (name, parent, offset) in ends {
        b.joint(name, JointKind::Revolute, Some(parent), offset, x);
    }
    let skeleton = Skeleton::new(b.joints, b.dofs, Vec::new(), Vec::new())
        .expect("the procedural skeleton is valid");
    (
        skeleton,
        Bones {
            hips,
            spine,
            chest,
            neck,
            head,
            clavicle,
            arm,
            forearm,
            hand,
            upleg,
            leg,
            foot,
        },
    )
}

/// The skeleton of the procedural character (the same for every variant).
pub fn procedural_skeleton() -> Skeleton {
    build_skeleton(&Anatomy::new()).0
}

// ---------------------------------------------------------------- primitives

#[derive(Clone, Copy, Debug)]
enum Shape {
    /// Tapered capsule (round cone) from `a` (radius `ra`) to `b` (radius `rb`).
    RoundCone { a: Vec3, b: Vec3, ra: f32, rb: f32 },
    /// Ellipsoid with orthonormal axes and radii (approximate distance).
    Ellipsoid {
        center: Vec3,
        axes: [Vec3; 3],
        radii: Vec3,
    },
    /// Elliptic frustum around the y axis from `y0` (radius `r0`) up to `y1`
    /// (radius `r1`), z radii scaled by `z_scale`, edges rounded by `round`.
    Frustum {
        center: Vec3,
        y0: f32,
        y1: f32,
        r0: f32,
        r1: f32,
        z_scale: f32,
        round: f32,
    },
}

/// Which body part a primitive is (labels, colours).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Part {
    Head,
    Neck,
    Torso,
    Pelvis,
    Clavicle(usize),
    UpperArm(usize),
    ForeArm(usize),
    Hand(usize),
    Thigh(usize),
    Shin(usize),
    Foot(usize),
    Skirt,
}

#[derive(Clone, Copy, Debug)]
struct Primitive {
    shape: Shape,
    part: Part,
    /// The joint it follows; the skirt distributes its weight (see `skirt_weights`).
    joint: usize,
    /// Cut flat at y = 0 (soles on the floor).
    floored: bool,
    lo: Vec3,
    hi: Vec3,
}

fn length2(v: glam::Vec2) -> f32 {
    v.length()
}

impl Primitive {
    fn distance(&self, p: Vec3) -> f32 {
        let d = self.shape.distance(p);
        if self.floored { d.max(-p.y) } else { d }
    }
}

impl Shape {
    fn distance(&self, p: Vec3) -> f32 {
        match *self {
            Shape::RoundCone { a, b, ra, rb } => round_cone(p, a, b, ra, rb),
            Shape::Ellipsoid {
                center,
                axes,
                radii,
            } => {
                let q = p - center;
                let l = Vec3::new(q.dot(axes[0]), q.dot(axes[1]), q.dot(axes[2]));
                let k0 = (l / radii).length();
                let k1 = (l / (radii * radii)).length();
                if k1 < 1e-12 {
                    -radii.min_element()
                } else {
                    k0 * (k0 - 1.0) / k1
                }
            }
            Shape::Frustum {
                center,
                y0,
                y1,
                r0,
                r1,
                z_scale,
                round,
            } => {
                let q = p - center;
                let q = Vec3::new(q.x, q.y, q.z / z_scale);
                let h = 0.5 * (y1 - y0) - round;
                let yc = 0.5 * (y0 + y1);
                capped_cone(Vec3::new(q.x, q.y - yc, q.z), h, r0 - round, r1 - round) - round
            }
        }
    }

    fn bounds(&self) -> (Vec3, Vec3) {
        match *self {
            Shape::RoundCone { a, b, ra, rb } => {
                let r = ra.max(rb);
                (a.min(b) - Vec3::splat(r), a.max(b) + Vec3::splat(r))
            }
            Shape::Ellipsoid { center, radii, .. } => {
                let r = radii.max_element();
                (center - Vec3::splat(r), center + Vec3::splat(r))
            }
            Shape::Frustum {
                center,
                y0,
                y1,
                r0,
                r1,
                z_scale,
                ..
            } => {
                let r = r0.max(r1);
                (
                    center + Vec3::new(-r, y0, -r * z_scale),
                    center + Vec3::new(r, y1, r * z_scale),
                )
            }
        }
    }
}

/// Exact signed distance to a round cone (Inigo Quilez).
fn round_cone(p: Vec3, a: Vec3, b: Vec3, r1: f32, r2: f32) -> f32 {
    let ba = b - a;
    let l2 = ba.dot(ba);
    let rr = r1 - r2;
    let a2 = l2 - rr * rr;
    let il2 = 1.0 / l2;
    let pa = p - a;
    let y = pa.dot(ba);
    let z = y - l2;
    let x2 = (pa * l2 - ba * y).length_squared();
    let y2 = y * y * l2;
    let z2 = z * z * l2;
    let k = rr.signum() * rr * rr * x2;
    if z.signum() * a2 * z2 > k {
        return (x2 + z2).sqrt() * il2 - r2;
    }
    if y.signum() * a2 * y2 < k {
        return (x2 + y2).sqrt() * il2 - r1;
    }
    ((x2 * a2 * il2).sqrt() + y * rr) * il2 - r1
}

/// Exact signed distance to a capped cone along y, from -h (radius r1) to +h
/// (radius r2) (Inigo Quilez).
fn capped_cone(p: Vec3, h: f32, r1: f32, r2: f32) -> f32 {
    use glam::Vec2;
    let q = Vec2::new(Vec2::new(p.x, p.z).length(), p.y);
    let k1 = Vec2::new(r2, h);
    let k2 = Vec2::new(r2 - r1, 2.0 * h);
    let ca = Vec2::new(
        q.x - q.x.min(if q.y < 0.0 { r1 } else { r2 }),
        q.y.abs() - h,
    );
    let cb = q - k1 + k2 * ((k1 - q).dot(k2) / k2.dot(k2)).clamp(0.0, 1.0);
    let s = if cb.x < 0.0 && ca.y < 0.0 { -1.0 } else { 1.0 };
    s * length2(ca).min(length2(cb))
}

/// Orthonormal frame with `d` first and `up` (projected) second.
fn frame(d: Vec3, up: Vec3) -> [Vec3; 3] {
    let d = d.normalize();
    let u = (up - d * up.dot(d)).normalize();
    [d, u, d.cross(u)]
}

/// Skirt geometry: waist and hem heights (m).
const SKIRT_WAIST_Y: f32 = 1.01;
const SKIRT_HEM_Y: f32 = 0.50;

fn primitives(a: &Anatomy, bones: &Bones, variant: Variant) -> Vec<Primitive> {
    let mut out = Vec::new();
    let mut add_floored = |shape: Shape, part: Part, joint: usize, floored: bool| {
        let (mut lo, hi) = shape.bounds();
        if floored {
            lo.y = lo.y.max(0.0);
        }
        out.push(Primitive {
            shape,
            part,
            joint,
            floored,
            lo,
            hi,
        });
    };
    macro_rules! add {
        ($shape:expr, $part:expr, $joint:expr $(,)?) => {
            add_floored($shape, $part, $joint, false)
        };
    }
    let ell = |center: Vec3, radii: Vec3| Shape::Ellipsoid {
        center,
        axes: [Vec3::X, Vec3::Y, Vec3::Z],
        radii,
    };
    let cone = |a: Vec3, b: Vec3, ra: f32, rb: f32| Shape::RoundCone { a, b, ra, rb };
    // Head and face.
    let head_c = Vec3::new(0.0, 1.605, 0.01);
    add!(
        ell(head_c, Vec3::new(0.075, 0.115, 0.095)),
        Part::Head,
        bones.head
    );
    add!(
        ell(Vec3::new(0.0, 1.565, 0.04), Vec3::new(0.062, 0.06, 0.07)),
        Part::Head,
        bones.head,
    ); // jaw
    add!(
        Shape::Ellipsoid {
            center: head_c + Vec3::new(0.0, -0.02, 0.088),
            axes: frame(Vec3::new(0.0, 1.0, 0.35), Vec3::Z),
            radii: Vec3::new(0.024, 0.018, 0.011),
        },
        Part::Head,
        bones.head,
    ); // nose
    add!(
        cone(
            Vec3::new(0.0, 1.42, -0.012),
            Vec3::new(0.0, 1.56, 0.0),
            0.052,
            0.048
        ),
        Part::Neck,
        bones.neck,
    );
    // Torso.
    add!(
        ell(Vec3::new(0.0, 1.25, 0.005), Vec3::new(0.155, 0.16, 0.105)),
        Part::Torso,
        bones.chest
    );
    add!(
        cone(
            Vec3::new(-0.11, 1.335, -0.005),
            Vec3::new(0.11, 1.335, -0.005),
            0.085,
            0.085
        ),
        Part::Torso,
        bones.chest,
    );
    add!(
        ell(Vec3::new(0.0, 1.09, 0.0), Vec3::new(0.135, 0.12, 0.095)),
        Part::Torso,
        bones.spine
    );
    add!(
        ell(Vec3::new(0.0, 0.93, -0.005), Vec3::new(0.165, 0.115, 0.105)),
        Part::Pelvis,
        bones.hips
    );
    for s in 0..2 {
        let d = a.arm_dir[s];
        let sg = if s == 0 { 1.0 } else { -1.0 };
        add!(
            cone(
                Vec3::new(sg * 0.05, 1.385, -0.01),
                Vec3::new(sg * 0.175, 1.385, -0.01),
                0.055,
                0.052,
            ),
            Part::Clavicle(s),
            bones.clavicle[s],
        );
        add!(
            cone(a.shoulder[s], a.elbow[s], 0.05, 0.038),
            Part::UpperArm(s),
            bones.arm[s]
        );
        add!(
            cone(a.elbow[s], a.wrist[s], 0.037, 0.026),
            Part::ForeArm(s),
            bones.forearm[s]
        );
        add!(
            Shape::Ellipsoid {
                center: a.wrist[s] + 0.085 * d,
                axes: frame(d, Vec3::Z),
                radii: Vec3::new(0.09, 0.045, 0.022),
            },
            Part::Hand(s),
            bones.hand[s],
        );
        add!(
            cone(a.hip[s], a.knee[s], 0.085, 0.052),
            Part::Thigh(s),
            bones.upleg[s]
        );
        add!(
            cone(a.knee[s], a.ankle[s], 0.05, 0.034),
            Part::Shin(s),
            bones.leg[s]
        );
        add!(
            ell(
                a.knee[s] + Vec3::new(0.0, -0.14, -0.02),
                Vec3::new(0.048, 0.11, 0.05)
            ),
            Part::Shin(s),
            bones.leg[s],
        ); // calf
        let x = a.ankle[s].x;
        add_floored(
            cone(
                Vec3::new(x, 0.05, -0.055),
                Vec3::new(x * 1.05, 0.04, 0.14),
                0.05,
                0.042,
            ),
            Part::Foot(s),
            bones.foot[s],
            true,
        );
    }
    if variant == Variant::Skirt {
        add!(
            Shape::Frustum {
                center: Vec3::new(0.0, 0.0, -0.005),
                y0: SKIRT_HEM_Y,
                y1: SKIRT_WAIST_Y,
                r0: 0.30,
                r1: 0.165,
                z_scale: 0.72,
                round: 0.01,
            },
            Part::Skirt,
            bones.hips,
        );
    }
    out
}

/// Exponential smooth-min of the distances: `m - k ln Σ exp(-(d_i - m) / k)`.
fn smooth_union(ds: &[f32], k: f32) -> f32 {
    let m = ds.iter().copied().fold(f32::INFINITY, f32::min);
    if !m.is_finite() {
        return m;
    }
    let s: f32 = ds.iter().map(|d| (-(d - m) / k).exp()).sum();
    m - k * s.ln()
}

/// Samples the body's smooth-union SDF on a grid, in blocks: a block far from
/// every primitive (or deep inside) gets a constant of the right sign, and
/// primitives that cannot matter in a block are skipped.
fn body_grid(prims: &[Primitive], voxel: f32) -> ScalarGrid {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for p in prims {
        lo = lo.min(p.lo);
        hi = hi.max(p.hi);
    }
    let margin = Vec3::splat(4.0 * voxel + 0.01);
    let lo = lo - margin;
    let hi = hi + margin;
    let dims = ((hi - lo) / voxel).ceil().as_uvec3() + glam::UVec3::ONE;
    let dims = [dims.x as usize, dims.y as usize, dims.z as usize];
    const B: usize = 8;
    let blocks = dims.map(|n| n.div_ceil(B));
    let half_diag = 3f32.sqrt() * 0.5 * (B - 1) as f32 * voxel * 1.25;
    let k = BLEND_RADIUS;
    let ln_n = (prims.len() as f32).ln();
    let point =
        |i: usize, j: usize, kk: usize| lo + voxel * Vec3::new(i as f32, j as f32, kk as f32);
    // Evaluate per block, then scatter.
    let block_ids: Vec<[usize; 3]> = (0..blocks[2])
        .flat_map(|bk| {
            (0..blocks[1]).flat_map(move |bj| (0..blocks[0]).map(move |bi| [bi, bj, bk]))
        })
        .collect();
    let results: Vec<Vec<f32>> = block_ids
        .par_iter()
        .map(|&[bi, bj, bk]| {
            let start = [bi * B, bj * B, bk * B];
            let end = [0, 1, 2].map(|a| (start[a] + B).min(dims[a]));
            let count = (end[0] - start[0]) * (end[1] - start[1]) * (end[2] - start[2]);
            let c = 0.5
                * (point(start[0], start[1], start[2]) + point(end[0] - 1, end[1] - 1, end[2] - 1));
            let dc: Vec<f32> = prims.iter().map(|p| p.distance(c)).collect();
            let dmin = dc.iter().copied().fold(f32::INFINITY, f32::min);
            if dmin - half_diag - k * ln_n > 2.0 * voxel {
                return vec![dmin - half_diag - k * ln_n; count];
            }
            if dmin + half_diag < -2.0 * voxel {
                return vec![dmin + half_diag; count];
            }
            let active: Vec<&Primitive> = prims
                .iter()
                .zip(&dc)
                .filter(|(_, d)| **d - half_diag < dmin + half_diag + 14.0 * k)
                .map(|(p, _)| p)
                .collect();
            let mut out = Vec::with_capacity(count);
            let mut ds = vec![0.0f32; active.len()];
            for kk in start[2]..end[2] {
                for j in start[1]..end[1] {
                    for i in start[0]..end[0] {
                        let q = point(i, j, kk);
                        for (d, p) in ds.iter_mut().zip(&active) {
                            *d = p.distance(q);
                        }
                        out.push(smooth_union(&ds, k));
                    }
                }
            }
            out
        })
        .collect();
    let mut values = vec![0.0f32; dims[0] * dims[1] * dims[2]];
    for (&[bi, bj, bk], block) in block_ids.iter().zip(&results) {
        let start = [bi * B, bj * B, bk * B];
        let end = [0, 1, 2].map(|a| (start[a] + B).min(dims[a]));
        let mut n = 0;
        for kk in start[2]..end[2] {
            for j in start[1]..end[1] {
                for i in start[0]..end[0] {
                    values[i + dims[0] * (j + dims[1] * kk)] = block[n];
                    n += 1;
                }
            }
        }
    }
    // The boundary must be outside for a closed surface.
    for kk in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let on_boundary = i == 0
                    || j == 0
                    || kk == 0
                    || i + 1 == dims[0]
                    || j + 1 == dims[1]
                    || kk + 1 == dims[2];
                if on_boundary {
                    let v = &mut values[i + dims[0] * (j + dims[1] * kk)];
                    *v = v.max(voxel);
                }
            }
        }
    }
    ScalarGrid {
        origin: lo.to_array(),
        spacing: voxel,
        dims,
        values,
    }
}

// ---------------------------------------------------------------- attributes

/// Per-vertex results of the construction.
struct VertexInfo {
    weights: Vec<(u32, f32)>,
    label: u8,
    color: [f32; 3],
    membership: f32,
}

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// How the skirt primitive's share is spread over hips and thighs at `p`:
/// the waist follows the hips, the hem mostly the thigh on its side.
fn skirt_weights(p: Vec3, bones: &Bones) -> [(usize, f32); 3] {
    let t = ((SKIRT_WAIST_Y - p.y) / (SKIRT_WAIST_Y - SKIRT_HEM_Y)).clamp(0.0, 1.0);
    let legs = 0.85 * smoothstep(0.0, 0.9, t);
    let left = smoothstep(-0.12, 0.12, p.x);
    [
        (bones.hips, 1.0 - legs),
        (bones.upleg[0], legs * left),
        (bones.upleg[1], legs * (1.0 - left)),
    ]
}

/// Trilinear value noise in [-1, 1] at `p / scale`.
fn value_noise(p: Vec3, scale: f32, seed: u64) -> f32 {
    let q = p / scale;
    let f = q.floor();
    let t = q - f;
    let s = t * t * (Vec3::splat(3.0) - 2.0 * t);
    let lattice = |i: i64, j: i64, k: i64| {
        // SplitMix64's first output for a state, as a stateless hash.
        let hash = |x: u64| SplitMix64::new(x).next_u64();
        let h = hash(
            seed ^ hash(
                (i as u64).wrapping_mul(73_856_093)
                    ^ (j as u64).wrapping_mul(19_349_663)
                    ^ (k as u64).wrapping_mul(83_492_791),
            ),
        );
        (h >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let (i, j, k) = (f.x as i64, f.y as i64, f.z as i64);
    let mut acc = 0.0;
    for c in 0..8 {
        let (dx, dy, dz) = ((c & 1) as i64, ((c >> 1) & 1) as i64, ((c >> 2) & 1) as i64);
        let w = (if dx == 1 { s.x } else { 1.0 - s.x })
            * (if dy == 1 { s.y } else { 1.0 - s.y })
            * (if dz == 1 { s.z } else { 1.0 - s.z });
        acc += w * lattice(i + dx, j + dy, k + dz);
    }
    acc
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
}

fn scale(c: [f32; 3], f: f32) -> [f32; 3] {
    c.map(|x| (x * f).clamp(0.0, 1.0))
}

/// Is `p` (on the head) in the hair region: top and back of the head.
fn is_hair(p: Vec3) -> bool {
    let q = p - Vec3::new(0.0, 1.605, 0.01);
    q.y > 0.075 || (q.y > 0.035 && q.z < 0.06) || (q.y > -0.07 && q.z < -0.035)
}

fn color_of(p: Vec3, label: u8, part: Part, seed: u64) -> [f32; 3] {
    let fine = value_noise(p, 0.012, seed);
    let mid = value_noise(p, 0.04, seed ^ 0x51);
    let skin = {
        let tone = [0.86, 0.67, 0.55];
        scale(tone, 1.0 + 0.05 * mid + 0.025 * fine)
    };
    match label {
        13 => {
            // Face features: eyes, brows, lips (only the head primitive has them).
            if part == Part::Head {
                let q = p - Vec3::new(0.0, 1.605, 0.01);
                let eye = (0..2).any(|s| {
                    let ex = if s == 0 { 0.032 } else { -0.032 };
                    q.z > 0.06 && ((q.x - ex).powi(2) + (q.y - 0.005).powi(2)).sqrt() < 0.013
                });
                let brow =
                    q.z > 0.06 && (q.y - 0.028).abs() < 0.006 && (q.x.abs() - 0.032).abs() < 0.02;
                let lips = q.z > 0.06 && (q.y + 0.06).abs() < 0.008 && q.x.abs() < 0.024;
                if eye {
                    return scale([0.12, 0.09, 0.07], 1.0 + 0.1 * fine);
                }
                if brow {
                    return [0.25, 0.16, 0.1];
                }
                if lips {
                    return scale([0.72, 0.38, 0.38], 1.0 + 0.05 * fine);
                }
            }
            skin
        }
        14..=17 => skin,
        2 => scale([0.24, 0.15, 0.08], 1.0 + 0.25 * fine + 0.1 * mid),
        5 => {
            // Horizontal stripes of three colours crossed by thin vertical lines.
            let navy = [0.16, 0.22, 0.48];
            let cream = [0.9, 0.87, 0.78];
            let red = [0.72, 0.16, 0.15];
            let band = ((p.y / 0.035).floor() as i64).rem_euclid(3);
            let mut c = [navy, cream, red][band as usize];
            let line = ((p.x + 0.3) / 0.06).fract();
            if line < 0.22 {
                c = mix(c, [0.1, 0.1, 0.12], 0.45);
            }
            scale(c, 1.0 + 0.06 * fine + 0.04 * mid)
        }
        9 => {
            if (0.955..0.99).contains(&p.y) {
                // Belt.
                return scale([0.32, 0.2, 0.11], 1.0 + 0.1 * fine);
            }
            let denim = [0.2, 0.29, 0.48];
            let streak = value_noise(
                Vec3::new(p.x * 3.0, p.y * 0.3, p.z * 3.0),
                0.02,
                seed ^ 0x77,
            );
            scale(denim, 1.0 + 0.14 * fine + 0.08 * streak + 0.05 * mid)
        }
        12 => {
            // Tartan: bands in height and in angle around the body axis.
            let ang = p.x.atan2(p.z);
            let u = ((ang / (std::f32::consts::TAU / 18.0)).floor() as i64).rem_euclid(2);
            let v = ((p.y / 0.05).floor() as i64).rem_euclid(2);
            let base = [0.12, 0.38, 0.22];
            let mut c = base;
            if u == 1 {
                c = mix(c, [0.7, 0.12, 0.12], 0.55);
            }
            if v == 1 {
                c = mix(c, [0.05, 0.08, 0.2], 0.45);
            }
            scale(c, 1.0 + 0.07 * fine + 0.04 * mid)
        }
        18 | 19 => {
            if p.y < 0.018 {
                scale([0.85, 0.84, 0.8], 1.0 + 0.04 * fine)
            } else {
                scale([0.13, 0.11, 0.1], 1.0 + 0.25 * fine + 0.15 * mid)
            }
        }
        _ => scale([0.5, 0.5, 0.5], 1.0 + 0.1 * fine),
    }
}

fn label_of(p: Vec3, prim: &Primitive, a: &Anatomy, variant: Variant) -> u8 {
    let skirt = variant == Variant::Skirt;
    let arm_skin = |s: usize| if s == 0 { 14 } else { 15 };
    let leg_cover = |s: usize| {
        if skirt {
            if s == 0 { 16 } else { 17 }
        } else {
            9
        }
    };
    match prim.part {
        Part::Head => {
            if is_hair(p) {
                2
            } else {
                13
            }
        }
        Part::Neck => {
            if p.y < 1.43 && p.z < 0.0 || p.y < 1.415 {
                5
            } else if is_hair(p) {
                2
            } else {
                13
            }
        }
        Part::Torso | Part::Clavicle(_) => 5,
        Part::Pelvis => {
            if p.y > 0.99 {
                5
            } else if skirt {
                12
            } else {
                9
            }
        }
        Part::UpperArm(s) => {
            let ab = a.elbow[s] - a.shoulder[s];
            let t = (p - a.shoulder[s]).dot(ab) / ab.length_squared();
            if t < 0.55 { 5 } else { arm_skin(s) }
        }
        Part::ForeArm(s) | Part::Hand(s) => arm_skin(s),
        Part::Thigh(s) => {
            if skirt && p.y > SKIRT_WAIST_Y - 0.15 {
                12
            } else {
                leg_cover(s)
            }
        }
        Part::Shin(s) => {
            if p.y < 0.1 {
                if s == 0 { 18 } else { 19 }
            } else {
                leg_cover(s)
            }
        }
        Part::Foot(s) => {
            if s == 0 {
                18
            } else {
                19
            }
        }
        Part::Skirt => 12,
    }
}

fn vertex_info(
    p: Vec3,
    prims: &[Primitive],
    a: &Anatomy,
    bones: &Bones,
    options: &CharacterOptions,
) -> VertexInfo {
    let ds: Vec<f32> = prims.iter().map(|q| q.distance(p)).collect();
    let m = ds.iter().copied().fold(f32::INFINITY, f32::min);
    let shares: Vec<f32> = ds.iter().map(|d| (-(d - m) / BLEND_RADIUS).exp()).collect();
    let total: f32 = shares.iter().sum();
    let mut per_joint: Vec<(u32, f32)> = Vec::new();
    let mut add = |j: usize, w: f32| {
        if let Some(e) = per_joint.iter_mut().find(|e| e.0 == j as u32) {
            e.1 += w;
        } else {
            per_joint.push((j as u32, w));
        }
    };
    let mut membership = 0.0;
    let mut best = 0;
    for (i, (prim, s)) in prims.iter().zip(&shares).enumerate() {
        let w = s / total;
        if shares[i] > shares[best] {
            best = i;
        }
        if prim.part == Part::Skirt {
            for (j, f) in skirt_weights(p, bones) {
                add(j, w * f);
            }
            let t = (SKIRT_WAIST_Y - p.y) / (SKIRT_WAIST_Y - SKIRT_HEM_Y);
            membership = w * smoothstep(0.0, 0.25, t);
        } else {
            add(prim.joint, w);
        }
    }
    per_joint.retain(|e| e.1 >= 1e-3);
    per_joint.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    per_joint.truncate(8);
    let sum: f32 = per_joint.iter().map(|e| e.1).sum();
    for e in &mut per_joint {
        e.1 /= sum;
    }
    per_joint.sort_by_key(|e| e.0);
    let prim = &prims[best];
    let label = label_of(p, prim, a, options.variant);
    VertexInfo {
        weights: per_joint,
        label,
        color: color_of(p, label, prim.part, options.seed),
        membership,
    }
}

// ---------------------------------------------------------------- character

/// Builds the procedural character (see the module documentation).
///
/// Takes 2–3 s on two cores at the default options. Options are
/// clamped to sane ranges, so every input gives a character: a closed 2-manifold,
/// single-component mesh with vertex colours and normals, within 2 % of
/// `target_vertices` (unless no decimation in reach kept the manifold, then the
/// nearest closed one).
pub fn procedural_character(options: &CharacterOptions) -> SynthCharacter {
    let mut options = options.clone();
    options.target_vertices = options.target_vertices.max(200);
    options.voxel_size = if options.voxel_size.is_finite() {
        options.voxel_size.clamp(0.002, 0.02)
    } else {
        0.005
    };
    let anatomy = Anatomy::new();
    let (skeleton, bones) = build_skeleton(&anatomy);
    let prims = primitives(&anatomy, &bones, options.variant);

    let grid = body_grid(&prims, options.voxel_size);
    let mut mesh = largest_component(&marching_tetrahedra(&grid, 0.0));
    drop(grid);
    taubin_smooth(&mut mesh, 4, 0.5, -0.53);
    // Quadric decimation alone leaves long slivers on limbs and the skirt;
    // decimate below the target and split the longest edges up to it.
    let coarse = decimate_closed(&mesh, (options.target_vertices as f64 * 0.6) as usize);
    let mut mesh = refine(coarse, options.target_vertices, &prims);

    let infos: Vec<VertexInfo> = mesh
        .positions
        .par_iter()
        .map(|p| vertex_info(Vec3::from_array(*p), &prims, &anatomy, &bones, &options))
        .collect();
    mesh.colors = Some(infos.iter().map(|i| i.color).collect());
    mesh.uvs = None;
    mesh.texture = None;
    mesh.recompute_normals();
    let weights =
        SkinWeights::from_lists(&infos.iter().map(|i| i.weights.clone()).collect::<Vec<_>>());
    let labels = infos.iter().map(|i| i.label).collect();
    let skirt = (options.variant == Variant::Skirt).then(|| Skirt {
        membership: infos.iter().map(|i| i.membership).collect(),
        hip_joint: bones.hips,
        leg_joints: bones.upleg,
    });
    let canonical_pose = skeleton.zero_pose();
    SynthCharacter {
        mesh,
        texture: None,
        skeleton,
        weights,
        canonical_pose,
        labels,
        skirt,
    }
}

fn body_sdf(prims: &[Primitive], p: Vec3) -> f32 {
    let ds: Vec<f32> = prims.iter().map(|q| q.distance(p)).collect();
    smooth_union(&ds, BLEND_RADIUS)
}

/// Newton steps of `p` onto the body's zero set (falls back to `p` when it wanders).
fn project(prims: &[Primitive], p: Vec3) -> Vec3 {
    let h = 2e-4;
    let mut q = p;
    for _ in 0..3 {
        let f = body_sdf(prims, q);
        if f.abs() < 1e-5 {
            break;
        }
        let g = Vec3::new(
            body_sdf(prims, q + Vec3::X * h) - body_sdf(prims, q - Vec3::X * h),
            body_sdf(prims, q + Vec3::Y * h) - body_sdf(prims, q - Vec3::Y * h),
            body_sdf(prims, q + Vec3::Z * h) - body_sdf(prims, q - Vec3::Z * h),
        ) / (2.0 * h);
        let g2 = g.length_squared();
        if g2 < 1e-6 {
            break;
        }
        q -= g * (f / g2);
    }
    if (q - p).length() > 0.02 || !q.is_finite() {
        p
    } else {
        q
    }
}

fn edge_map(triangles: &[[u32; 3]]) -> std::collections::HashMap<(u32, u32), Vec<u32>> {
    let mut map: std::collections::HashMap<(u32, u32), Vec<u32>> = std::collections::HashMap::new();
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            map.entry((a.min(b), a.max(b))).or_default().push(t as u32);
        }
    }
    map
}

/// The vertex of `tri` opposite the edge {a, b}, and whether the triangle runs a → b.
fn opposite(tri: [u32; 3], a: u32, b: u32) -> (u32, bool) {
    for k in 0..3 {
        let (u, v, w) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
        if u == a && v == b {
            return (w, true);
        }
        if u == b && v == a {
            return (w, false);
        }
    }
    unreachable!("the triangle has the edge")
}

fn tri_normal(p: &[[f32; 3]], t: [u32; 3]) -> Vec3 {
    let [a, b, c] = t.map(|v| Vec3::from_array(p[v as usize]));
    (b - a).cross(c - a)
}

/// Splits the longest edges (new vertices projected onto the body) until the
/// mesh has `target` vertices, then improves valences by edge flips and
/// relaxes vertices tangentially (projected back). Keeps a closed manifold.
fn refine(mut mesh: Mesh, target: usize, prims: &[Primitive]) -> Mesh {
    let mut tris = std::mem::take(&mut mesh.triangles);
    let mut pos = std::mem::take(&mut mesh.positions);
    while pos.len() < target {
        let map = edge_map(&tris);
        let mut edges: Vec<((u32, u32), f32)> = map
            .iter()
            .filter(|(_, t)| t.len() == 2)
            .map(|(&(a, b), _)| {
                let l = (Vec3::from_array(pos[a as usize]) - Vec3::from_array(pos[b as usize]))
                    .length();
                ((a, b), l)
            })
            .collect();
        edges.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
        let mut touched = vec![false; tris.len()];
        let need = target - pos.len();
        let mut done = 0;
        for ((a, b), _) in edges {
            if done == need {
                break;
            }
            let ts = &map[&(a, b)];
            if ts.iter().any(|&t| touched[t as usize]) {
                continue;
            }
            let mid = 0.5 * (Vec3::from_array(pos[a as usize]) + Vec3::from_array(pos[b as usize]));
            let m = pos.len() as u32;
            pos.push(project(prims, mid).to_array());
            for &t in ts {
                let (w, forward) = opposite(tris[t as usize], a, b);
                let (u, v) = if forward { (a, b) } else { (b, a) };
                tris[t as usize] = [u, m, w];
                tris.push([m, v, w]);
                touched[t as usize] = true;
            }
            done += 1;
        }
        if done == 0 {
            break;
        }
    }
    // Valence-improving flips.
    for _ in 0..4 {
        let map = edge_map(&tris);
        let mut valence = vec![0i32; pos.len()];
        for &(a, b) in map.keys() {
            valence[a as usize] += 1;
            valence[b as usize] += 1;
        }
        let mut existing: std::collections::HashSet<(u32, u32)> = map.keys().copied().collect();
        let mut keys: Vec<(u32, u32)> = map.keys().copied().collect();
        keys.sort_unstable();
        let mut touched = vec![false; tris.len()];
        let mut flips = 0;
        for (a, b) in keys {
            let ts = &map[&(a, b)];
            if ts.len() != 2 || ts.iter().any(|&t| touched[t as usize]) {
                continue;
            }
            let (t1, t2) = (ts[0] as usize, ts[1] as usize);
            let (w1, f1) = opposite(tris[t1], a, b);
            let (w2, _) = opposite(tris[t2], a, b);
            let (u, v) = if f1 { (a, b) } else { (b, a) };
            if w1 == w2 || existing.contains(&(w1.min(w2), w1.max(w2))) {
                continue;
            }
            let dev = |x: i32| (x - 6).abs();
            let [vu, vv, vw1, vw2] = [u, v, w1, w2].map(|x| valence[x as usize]);
            if vu <= 3 || vv <= 3 {
                continue;
            }
            let before = dev(vu) + dev(vv) + dev(vw1) + dev(vw2);
            let after = dev(vu - 1) + dev(vv - 1) + dev(vw1 + 1) + dev(vw2 + 1);
            if after >= before {
                continue;
            }
            let n1 = [w1, u, w2];
            let n2 = [w2, v, w1];
            let old = tri_normal(&pos, tris[t1]).normalize_or_zero()
                + tri_normal(&pos, tris[t2]).normalize_or_zero();
            let ok = [n1, n2].iter().all(|&t| {
                let n = tri_normal(&pos, t);
                n.length() > 1e-9 && n.normalize().dot(old.normalize_or_zero()) > 0.5
            });
            if !ok {
                continue;
            }
            tris[t1] = n1;
            tris[t2] = n2;
            touched[t1] = true;
            touched[t2] = true;
            existing.remove(&(a, b));
            existing.insert((w1.min(w2), w1.max(w2)));
            for (x, d) in [(u, -1), (v, -1), (w1, 1), (w2, 1)] {
                valence[x as usize] += d;
            }
            flips += 1;
        }
        if flips == 0 {
            break;
        }
    }
    // Tangential relaxation, projected back; an iteration that flips a triangle is undone.
    let rings = vinecs_geometry::topology::vertex_neighbors(pos.len(), &tris);
    for _ in 0..3 {
        let normals =
            vinecs_geometry::normals::vertex_normals(&Mesh::new(pos.clone(), tris.clone()));
        let next: Vec<[f32; 3]> = (0..pos.len())
            .into_par_iter()
            .map(|v| {
                let p = Vec3::from_array(pos[v]);
                let ring = &rings[v];
                if ring.is_empty() {
                    return pos[v];
                }
                let c = ring
                    .iter()
                    .map(|&u| Vec3::from_array(pos[u as usize]))
                    .sum::<Vec3>()
                    / ring.len() as f32;
                let n = Vec3::from_array(normals[v]);
                let d = c - p;
                project(prims, p + 0.5 * (d - n * d.dot(n))).to_array()
            })
            .collect();
        let folded = tris.iter().any(|&t| {
            let (a, b) = (tri_normal(&pos, t), tri_normal(&next, t));
            a.dot(b) <= 0.0 || b.length() < 1e-10
        });
        if folded {
            break;
        }
        pos = next;
    }
    mesh.positions = pos;
    mesh.triangles = tris;
    mesh.normals = None;
    mesh
}

/// Decimates to `target` keeping a closed single-component manifold, trying
/// nearby targets when one fails; the input itself if none works.
fn decimate_closed(mesh: &Mesh, target: usize) -> Mesh {
    let ok = |m: &Mesh| {
        let t = MeshTopology::of(m);
        t.is_closed_manifold() && t.components == 1 && t.unreferenced_vertices == 0
    };
    for f in [1.0, 1.008, 0.992, 1.014, 0.986] {
        let t = (target as f64 * f).round() as usize;
        if let Ok(m) = decimate(mesh, t)
            && ok(&m)
        {
            return m;
        }
    }
    mesh.clone()
}

/// A Skeletool skin of the character's weights: one bone per weighted joint,
/// named by the joint's name up to its first `_`, so
/// `vinecs_skeleton::skeletool::write_skin` writes a file that maps back onto the
/// same joints.
pub fn skeletool_skin(character: &SynthCharacter) -> Skin {
    let mut used: Vec<usize> = character
        .weights
        .joints()
        .iter()
        .map(|&j| j as usize)
        .collect();
    used.sort_unstable();
    used.dedup();
    let bone_names = used
        .iter()
        .map(|&j| {
            let name = &character.skeleton.joints[j].name;
            name.split('_').next().unwrap_or(name).to_string()
        })
        .collect();
    Skin {
        bone_names,
        bone_joints: used,
        weights: character.weights.clone(),
    }
}

// ---------------------------------------------------------------- from files

/// Loads a Skeletool `.character` (skeleton, OBJ mesh in millimetres, skin,
/// rest pose) as a synthetic-capture character: positions in metres, the
/// OBJ's texture (if its material names one) as `texture`, canonical pose = the
/// character's rest pose, weights = the file's (artist) weights. Labels come
/// from `segmentation.txt` beside the `.character` file when present (one
/// integer per vertex; this format's 0 (clothing) becomes 5 upper-clothes and
/// 18 (skin and shoes) becomes 13 skin, other values are kept as LIP ids);
/// without it every vertex is 0 (unlabelled).
pub fn character_from_files(character: &Path) -> Result<SynthCharacter, CharacterError> {
    let ch = vinecs_skeleton::skeletool::read_character(character)?;
    let mut mesh = vinecs_geometry::read_obj(&ch.mesh_path)?;
    for p in &mut mesh.positions {
        *p = p.map(|x| x * 0.001);
    }
    let n = mesh.vertex_count();
    let inconsistent = |path: &Path, message: String| CharacterError::Inconsistent {
        path: path.display().to_string(),
        message,
    };
    if ch.skin.weights.vertex_count() != n {
        return Err(inconsistent(
            character,
            format!(
                "the skin has {} vertices, the mesh {n}",
                ch.skin.weights.vertex_count()
            ),
        ));
    }
    let texture = match &mesh.texture {
        Some(t) if t.is_file() => Some(vinecs_capture::image::read_rgb(t)?),
        _ => None,
    };
    let dir = character.parent().unwrap_or(Path::new(""));
    let seg = dir.join("segmentation.txt");
    let labels = if seg.is_file() {
        let text = vinecs_geometry::io::read_text(&seg)?;
        let mut labels = Vec::with_capacity(n);
        for (line_no, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            let v: u32 = line.parse().map_err(|_| {
                FileError::invalid(
                    &seg,
                    format!("line {}: `{line}` is not a label", line_no + 1),
                )
            })?;
            labels.push(match v {
                0 => 5,
                18 => 13,
                v if v < 20 => v as u8,
                v => {
                    return Err(FileError::invalid(
                        &seg,
                        format!("line {}: label {v} is not a LIP class (0-19)", line_no + 1),
                    )
                    .into());
                }
            });
        }
        if labels.len() != n {
            return Err(inconsistent(
                &seg,
                format!("{} labels for {n} vertices", labels.len()),
            ));
        }
        labels
    } else {
        vec![0; n]
    };
    if mesh.normals.is_none() {
        mesh.recompute_normals();
    }
    Ok(SynthCharacter {
        mesh,
        texture,
        skeleton: ch.skeleton,
        weights: ch.skin.weights,
        canonical_pose: ch.rest_pose,
        labels,
        skirt: None,
    })
}

/// Positions of the canonical pose's joints (for tests and tools).
pub fn joint_positions(character: &SynthCharacter) -> Vec<DVec3> {
    character
        .skeleton
        .joint_positions(&character.canonical_pose)
        .expect("the canonical pose matches the skeleton")
}
