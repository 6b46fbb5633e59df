//! Bone-heat skinning weights (Baran & Popović 2007, "Pinocchio"), and the
//! variant of Blender's armature "automatic weights".
//!
//! For every skinning joint `j` the weights `w_j` solve the heat equilibrium
//! `(-Δ + H) w_j = H p_j`, with Δ the area-normalized cotangent Laplacian,
//! `H_ii = k c / d_i²` where `d_i` is the distance from vertex `i` to its nearest
//! *visible* bone segment and `k` the number of visible segments within a
//! relative tie tolerance of that distance, and
//! `p_ij = (visible tied segments of j) / k` (0 when nothing is visible).
//!
//! **Visibility.** A segment is visible from a vertex when the straight path from
//! the vertex to the segment's closest point stays inside the volume, allowing it
//! to leave by at most `outside_tolerance` × the mesh's largest bounding-box
//! extent. Pinocchio's own `canSee` works the same way on its distance field, with
//! 0.002 in its unit-box coordinates (about 0.2 % of the model's size). A ray cast
//! from the vertex (its own triangles ignored) that meets nothing settles it;
//! otherwise the signed distance is sampled along the path, every half tolerance
//! or finer. The closest point itself must lie inside within the tolerance, so a
//! bone outside the mesh is never seen through the air. `outside_tolerance = 0`
//! is the strict ray test of Blender's code and of vinecs before (any crossing
//! hides; the end point is not checked).
//!
//! **Nearest visible.** Pinocchio's paper, and both its and Blender's code, heat a
//! vertex only from its nearest segment and only if that one is visible (H = 0
//! otherwise; Pinocchio's source notes it would rather take the nearest visible
//! bone once visibility is robust). With `nearest_visible` a vertex whose nearest
//! segment is hidden takes its heat from the nearest segment it does see. On the
//! `anny_cmu0101` template (docs/rig.md) the strict rules leave 30 % of the
//! vertices without heat: digits that share one bone, the chin in front of the
//! throat-level head joint, eye sockets, armpits.
//!
//! **The symmetric form.** Pinocchio writes row `i` as
//! `D_i Σ_j (cot α + cot β)(w_i − w_j) + H_i w_i = H_i p_i` with
//! `D_i = 1 / Σ_t |e1 × e2| = 1 / (2 A_i)`, `A_i` the summed area of the
//! triangles around `i`. Multiplying row `i` by `1 / (2 D_i)` gives the
//! symmetric positive-definite system solved here:
//!
//! `(L + diag(A_i H_i)) w = diag(A_i H_i) p`, `L` = [`cotangent_laplacian`]
//! (half-cotangent weights, `L = D − W`).
//!
//! Blender scales rows by `1 / (4 V_i)` instead, `V_i` the mixed Voronoi area, so
//! its symmetric form uses `4 V_i` in place of `A_i` (`voronoi_area`; on a
//! regular mesh `4 V_i ≈ 4 A_i / 3`, so it acts as a heat constant c ≈ 4/3).
//! Each of Blender's terms is an option of its own (`voronoi_area`,
//! `facing_distance`, `front_facing_occluders`, `weight_ramp`, and the tie
//! tolerance); the presets set them all one way or the other. All joints share one
//! sparse Cholesky factorization (faer, f64, AMD ordering) and one
//! multi-right-hand-side solve, one column per skinning joint (by linearity the
//! sum of its segments' columns).
//!
//! **After the solve** each weight is clipped to [0, 1]; Pinocchio drops weights
//! below `min_weight` (1e-3 here; Pinocchio's own code keeps down to 1e-8: the
//! difference is invisible after renormalization and keeps the weights sparse);
//! Blender maps weights below 0.025 to 0 and ramps [0.025, 0.05] linearly onto
//! [0, 0.05]. Weights are renormalized to sum to 1. A vertex left without any
//! weight (possible only when no heat reaches its part of the mesh) gets weight 1
//! on the joint of its nearest segment; [`HeatStats::fallback_vertices`]
//! counts them.
//!
//! [`cotangent_laplacian`]: vinecs_geometry::laplacian::cotangent_laplacian

use crate::{BoneSegment, RigError};
use faer::linalg::solvers::SolveCore;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, Side};
use glam::{DVec3, Vec3A};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;
use vinecs_geometry::laplacian::{cotangent_laplacian, incident_areas, voronoi_areas};
use vinecs_geometry::topology::vertex_triangles;
use vinecs_geometry::{Mesh, MeshTopology, TriangleBvh};
use vinecs_skeleton::SkinWeights;

/// Which bone-heat formulation a preset follows. The behaviour itself is set by
/// the fields of [`BoneHeatOptions`] (`voronoi_area`, `facing_distance`,
/// `front_facing_occluders`, `weight_ramp`, `tie_tolerance`), which the presets
/// [`BoneHeatOptions::pinocchio`] and [`BoneHeatOptions::blender`] fill in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoneHeatVariant {
    /// Baran & Popović 2007: Euclidean distance to the bone, incident-area normalization.
    #[default]
    Pinocchio,
    /// Blender's automatic weights: the distance is divided by `(cos θ + 1.001) / 2`
    /// (θ between the vertex normal and the direction from the bone to the vertex),
    /// only front-facing hits occlude, Voronoi-area normalization, and the
    /// 0.025–0.05 weight ramp.
    Blender,
}

impl BoneHeatVariant {
    /// True for [`BoneHeatVariant::Blender`]: the variant's own choice of every
    /// Blender-specific term.
    fn is_blender(self) -> bool {
        self == BoneHeatVariant::Blender
    }
}

/// Parameters of [`bone_heat`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "BoneHeatOptionsFile")]
pub struct BoneHeatOptions {
    /// The preset these options started from (a label; the fields below decide).
    pub variant: BoneHeatVariant,
    /// The heat constant `c` in `H_ii = k c / d²` (1 in Pinocchio and Blender).
    pub heat_weight: f64,
    /// Segments within `d_min · (1 + tie_tolerance)` of the nearest share its heat.
    pub tie_tolerance: f64,
    /// Distances are floored at this many metres before `1 / d²`.
    pub min_distance: f64,
    /// Pinocchio variant: weights below this are dropped before renormalization.
    pub min_weight: f32,
    /// Test visibility with ray casts (off: every tied segment counts as visible).
    pub visibility: bool,
    /// Rays stop this fraction of their length short of the bone, so a bone lying
    /// on (or slightly outside) the surface still counts as visible.
    pub end_tolerance: f64,
    /// How far (a fraction of the mesh's largest bounding-box extent) the path from
    /// a vertex to a bone may leave the volume and still see it (see the module
    /// docs); 0 is the strict ray test. Missing in older `rig.json` files, which
    /// were made with the strict test.
    #[serde(default)]
    pub outside_tolerance: f64,
    /// A vertex whose nearest segment is hidden takes its heat from the nearest
    /// segment it sees, instead of none. Missing (false) in older `rig.json` files.
    #[serde(default)]
    pub nearest_visible: bool,
    /// The area factor `s_i` of the symmetric system: `4 V_i` (mixed Voronoi area,
    /// Blender) instead of `A_i` (summed incident triangle areas, Pinocchio).
    /// Missing in older `rig.json` files: the variant's choice.
    pub voronoi_area: bool,
    /// Divide the heat distance by `(cos θ + 1.001) / 2` (Blender), θ between the
    /// vertex normal and the direction from the bone point to the vertex.
    pub facing_distance: bool,
    /// Only hits on a triangle's front side stop a visibility ray (Blender).
    pub front_facing_occluders: bool,
    /// After the solve, drop weights below 0.025 and ramp [0.025, 0.05] linearly
    /// onto [0, 0.05] (Blender) instead of dropping those below `min_weight`.
    pub weight_ramp: bool,
}

/// [`BoneHeatOptions`] as stored in `rig.json`: the per-term fields are missing
/// in files written before they existed, and then follow the variant.
#[derive(Deserialize)]
struct BoneHeatOptionsFile {
    variant: BoneHeatVariant,
    heat_weight: f64,
    tie_tolerance: f64,
    min_distance: f64,
    min_weight: f32,
    visibility: bool,
    end_tolerance: f64,
    #[serde(default)]
    outside_tolerance: f64,
    #[serde(default)]
    nearest_visible: bool,
    voronoi_area: Option<bool>,
    facing_distance: Option<bool>,
    front_facing_occluders: Option<bool>,
    weight_ramp: Option<bool>,
}

impl From<BoneHeatOptionsFile> for BoneHeatOptions {
    fn from(f: BoneHeatOptionsFile) -> Self {
        let own = f.variant.is_blender();
        BoneHeatOptions {
            variant: f.variant,
            heat_weight: f.heat_weight,
            tie_tolerance: f.tie_tolerance,
            min_distance: f.min_distance,
            min_weight: f.min_weight,
            visibility: f.visibility,
            end_tolerance: f.end_tolerance,
            outside_tolerance: f.outside_tolerance,
            nearest_visible: f.nearest_visible,
            voronoi_area: f.voronoi_area.unwrap_or(own),
            facing_distance: f.facing_distance.unwrap_or(own),
            front_facing_occluders: f.front_facing_occluders.unwrap_or(own),
            weight_ramp: f.weight_ramp.unwrap_or(own),
        }
    }
}

/// The default [`BoneHeatOptions::outside_tolerance`]: 0.5 % of the model's size
/// (8 mm on a 1.7 m body). Chosen on `anny_cmu0101` and checked on ddc (docs/rig.md).
pub const DEFAULT_OUTSIDE_TOLERANCE: f64 = 0.005;

impl BoneHeatOptions {
    /// Pinocchio's constants: c = 1, distance floor 0.1 mm, weights below 1e-3
    /// dropped, incident-area factor, Euclidean distance; vinecs' visibility
    /// (tolerance [`DEFAULT_OUTSIDE_TOLERANCE`], nearest visible segment). The tie
    /// tolerance is 1e-4 (Blender's `DISTANCE_EPSILON`) rather than Pinocchio's
    /// 1e-5 (its `1.00001`): of the Blender terms tried one at a time it is the
    /// only one that helps both anny_cmu0101 and ddc, slightly (docs/rig.md).
    pub fn pinocchio() -> Self {
        BoneHeatOptions {
            variant: BoneHeatVariant::Pinocchio,
            heat_weight: 1.0,
            tie_tolerance: BLENDER_TIE_TOLERANCE,
            min_distance: 1e-4,
            min_weight: 1e-3,
            visibility: true,
            end_tolerance: 1e-3,
            outside_tolerance: DEFAULT_OUTSIDE_TOLERANCE,
            nearest_visible: true,
            voronoi_area: false,
            facing_distance: false,
            front_facing_occluders: false,
            weight_ramp: false,
        }
    }

    /// These options with the original visibility rule of Pinocchio's paper and
    /// Blender's code: the strict ray test, and heat only from the nearest segment.
    pub fn strict_visibility(self) -> Self {
        BoneHeatOptions {
            outside_tolerance: 0.0,
            nearest_visible: false,
            ..self
        }
    }

    /// Blender's constants: c = 1, tie tolerance 1e-4 (`DISTANCE_EPSILON`),
    /// distance floor 1e-4, `4 V_i` area factor, facing distance factor,
    /// front-facing occluders, the 0.025–0.05 weight ramp.
    pub fn blender() -> Self {
        BoneHeatOptions {
            variant: BoneHeatVariant::Blender,
            tie_tolerance: BLENDER_TIE_TOLERANCE,
            voronoi_area: true,
            facing_distance: true,
            front_facing_occluders: true,
            weight_ramp: true,
            ..Self::pinocchio()
        }
    }

    /// The constants of `variant`.
    pub fn for_variant(variant: BoneHeatVariant) -> Self {
        match variant {
            BoneHeatVariant::Pinocchio => Self::pinocchio(),
            BoneHeatVariant::Blender => Self::blender(),
        }
    }
}

impl Default for BoneHeatOptions {
    fn default() -> Self {
        Self::pinocchio()
    }
}

/// Blender's `DISTANCE_EPSILON`: the relative tie tolerance of both presets.
const BLENDER_TIE_TOLERANCE: f64 = 1e-4;
/// Blender's `WEIGHT_LIMIT_END`: below this a weight is dropped.
const BLENDER_LIMIT_END: f32 = 0.025;
/// Blender's `WEIGHT_LIMIT_START`: between the two limits weights ramp linearly.
const BLENDER_LIMIT_START: f32 = 0.05;

/// Figures of one bone-heat run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HeatStats {
    /// Vertices.
    pub vertices: usize,
    /// Bone segments.
    pub bones: usize,
    /// Right-hand sides (distinct skinning joints with a segment).
    pub columns: usize,
    /// Vertices that see no segment they may take heat from (H = 0): with
    /// `nearest_visible`, none at all; otherwise none of their nearest.
    pub unheated_vertices: usize,
    /// Vertices whose nearest segment is hidden (heated from a farther visible one
    /// when `nearest_visible`, else unheated).
    #[serde(default)]
    pub hidden_nearest_vertices: usize,
    /// Vertices whose weights all vanished and fell back to their nearest segment.
    pub fallback_vertices: usize,
    /// Seconds for distances and visibility rays.
    pub visibility_seconds: f64,
    /// Seconds for assembling the system and the Cholesky factorization.
    pub factor_seconds: f64,
    /// Seconds for the multi-column solve and the post-processing.
    pub solve_seconds: f64,
}

/// The result of [`bone_heat_detailed`]: weights and figures.
#[derive(Clone, Debug, PartialEq)]
pub struct BoneHeat {
    /// Normalized sparse weights, indexed by skeleton joint.
    pub weights: SkinWeights,
    /// Figures of the run.
    pub stats: HeatStats,
}

/// The assembled heat-equilibrium system, before solving (see the module docs).
#[derive(Clone, Debug)]
pub struct HeatSystem {
    /// `L + diag(s_i H_i)`, both triangles stored, `s_i` the area factor.
    pub matrix: SparseColMat<usize, f64>,
    /// Right-hand sides `s_i H_i p_ij`, column-major: vertex `i`, column `c` at `c * n + i`.
    pub rhs: Vec<f64>,
    /// The skinning joint of each column.
    pub columns: Vec<usize>,
    /// `H_ii` per vertex (0 where no nearest segment is visible).
    pub heat: Vec<f64>,
    /// The area factor `s_i` per vertex (`A_i`, or `4 V_i` with `voronoi_area`).
    pub area: Vec<f64>,
    /// Per vertex, the visible tied nearest segments (indices into the bone list).
    pub sources: Vec<Vec<u32>>,
    /// Per vertex, the nearest segment by plain Euclidean distance (the fallback).
    pub nearest: Vec<u32>,
    /// Vertices whose nearest segment (by the heat distance) is hidden.
    pub hidden_nearest: usize,
    /// Seconds spent on distances and rays.
    pub visibility_seconds: f64,
}

impl HeatSystem {
    /// Vertex count.
    pub fn vertex_count(&self) -> usize {
        self.heat.len()
    }

    /// Factorizes the matrix once and solves all columns at once; returns the raw
    /// (unclipped) solution, column-major like `rhs`.
    pub fn solve(&self) -> Result<Vec<f64>, RigError> {
        Ok(self.solve_timed()?.0)
    }

    fn solve_timed(&self) -> Result<(Vec<f64>, f64, f64), RigError> {
        let n = self.vertex_count();
        let c = self.columns.len();
        let t0 = Instant::now();
        let llt = self
            .matrix
            .as_ref()
            .sp_cholesky(Side::Lower)
            .map_err(|e| RigError::Factorization(format!("{e:?}")))?;
        let factor = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let mut x = Mat::<f64>::from_fn(n, c, |i, j| self.rhs[j * n + i]);
        llt.solve_in_place_with_conj(Conj::No, x.as_mut());
        let mut out = vec![0.0; n * c];
        for j in 0..c {
            for i in 0..n {
                out[j * n + i] = x[(i, j)];
            }
        }
        if out.iter().any(|v| !v.is_finite()) {
            return Err(RigError::Factorization(
                "the solution is not finite (ill-conditioned system)".into(),
            ));
        }
        Ok((out, factor, t1.elapsed().as_secs_f64()))
    }
}

/// Checks the mesh (finite, valid, closed connected manifold) and the bones.
fn check_input(mesh: &Mesh, bones: &[BoneSegment], n_joints: usize) -> Result<(), RigError> {
    if let Some((vertex, p)) = mesh
        .positions
        .iter()
        .enumerate()
        .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
    {
        return Err(RigError::NonFinitePosition {
            vertex,
            position: *p,
        });
    }
    mesh.validate().map_err(RigError::InvalidMesh)?;
    if mesh.triangles.is_empty() {
        return Err(RigError::InvalidMesh("the mesh has no triangles".into()));
    }
    let topology = MeshTopology::of(mesh);
    if !topology.is_closed_manifold() || topology.components != 1 {
        return Err(RigError::NotClosedManifold {
            problems: topology.describe_problems(),
        });
    }
    if topology.unreferenced_vertices > 0 {
        return Err(RigError::InvalidMesh(format!(
            "{} vertices belong to no triangle",
            topology.unreferenced_vertices
        )));
    }
    if bones.is_empty() {
        return Err(RigError::InvalidBones("no bone segments".into()));
    }
    for (k, b) in bones.iter().enumerate() {
        if b.joint >= n_joints {
            return Err(RigError::InvalidBones(format!(
                "bone {k} moves with joint {} but there are {n_joints} joints",
                b.joint
            )));
        }
        if !(b.a.is_finite() && b.b.is_finite()) {
            return Err(RigError::InvalidBones(format!(
                "bone {k} has a non-finite end point"
            )));
        }
    }
    Ok(())
}

/// Assembles the heat system (distances, visibility, matrix, right-hand sides)
/// without solving it; [`bone_heat`] is this plus [`HeatSystem::solve`] and the
/// post-processing. Exposed so the system can be checked independently.
pub fn heat_system(
    mesh: &Mesh,
    bones: &[BoneSegment],
    n_joints: usize,
    options: &BoneHeatOptions,
) -> Result<HeatSystem, RigError> {
    check_input(mesh, bones, n_joints)?;
    if !(options.heat_weight.is_finite() && options.heat_weight > 0.0) {
        return Err(RigError::Input(format!(
            "heat_weight must be positive, got {}",
            options.heat_weight
        )));
    }
    if !(options.outside_tolerance.is_finite() && options.outside_tolerance >= 0.0) {
        return Err(RigError::Input(format!(
            "outside_tolerance must be finite and non-negative, got {}",
            options.outside_tolerance
        )));
    }
    let n = mesh.vertex_count();
    let positions = &mesh.positions;
    let triangles = &mesh.triangles;
    let facing = options.facing_distance;

    let t0 = Instant::now();
    let bvh = TriangleBvh::new(positions, triangles);
    let incident = vertex_triangles(n, triangles);
    let face_normals: Vec<Vec3A> = vinecs_geometry::normals::face_normals(positions, triangles)
        .into_iter()
        .map(Vec3A::from)
        .collect();
    let vertex_normals: Vec<DVec3> = if facing {
        vinecs_geometry::normals::vertex_normals(mesh)
            .into_iter()
            .map(|n| DVec3::from(n.map(f64::from)))
            .collect()
    } else {
        Vec::new()
    };
    let tie = 1.0 + options.tie_tolerance.max(0.0);
    let tester = Visibility::new(
        mesh,
        &bvh,
        &face_normals,
        bones,
        options,
        options.front_facing_occluders,
    );
    // Per vertex: (visible tied segments, nearest segment, heat distance, nearest hidden).
    let per_vertex: Vec<(Vec<u32>, u32, f64, bool)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let p = DVec3::from(positions[i].map(f64::from));
            let mut nearest = (f64::INFINITY, 0u32);
            let dist: Vec<(f64, DVec3)> = bones
                .iter()
                .enumerate()
                .map(|(k, b)| {
                    let q = b.closest_point(p);
                    let d = (p - q).length();
                    if d < nearest.0 {
                        nearest = (d, k as u32);
                    }
                    let hd = if facing {
                        let cosine = (p - q)
                            .try_normalize()
                            .map_or(1.0, |u| u.dot(vertex_normals[i]));
                        d / (0.5 * (cosine + 1.001))
                    } else {
                        d
                    };
                    (hd, q)
                })
                .collect();
            // Segments by heat distance (ties by index, so the result is deterministic).
            let mut order: Vec<u32> = (0..bones.len() as u32).collect();
            order.sort_unstable_by(|&a, &b| {
                dist[a as usize]
                    .0
                    .total_cmp(&dist[b as usize].0)
                    .then(a.cmp(&b))
            });
            let best = dist[order[0] as usize].0;
            let inc = &incident[i];
            let mut sources = Vec::new();
            let mut seen: Option<f64> = None;
            for &k in &order {
                let (hd, q) = dist[k as usize];
                // Ties are taken around the nearest visible segment, or around the
                // nearest one without `nearest_visible`.
                let limit = match (seen, options.nearest_visible) {
                    (Some(d), true) => d,
                    (None, true) => f64::INFINITY,
                    (_, false) => best,
                };
                if hd > limit * tie {
                    break;
                }
                if !options.visibility || tester.visible(inc, p, q, k as usize) {
                    seen.get_or_insert(hd);
                    sources.push(k);
                }
            }
            sources.sort_unstable();
            let hidden = seen.is_none_or(|d| d > best * tie);
            (sources, nearest.1, seen.unwrap_or(best), hidden)
        })
        .collect();
    let visibility_seconds = t0.elapsed().as_secs_f64();

    // Columns: distinct joints that own a segment, in first-seen order.
    let mut column_of = vec![usize::MAX; n_joints];
    let mut columns = Vec::new();
    for b in bones {
        if column_of[b.joint] == usize::MAX {
            column_of[b.joint] = columns.len();
            columns.push(b.joint);
        }
    }
    let area = if options.voronoi_area {
        voronoi_areas(positions, triangles)
            .into_iter()
            .map(|v| 4.0 * v)
            .collect()
    } else {
        incident_areas(positions, triangles)
    };
    let mut heat = vec![0.0; n];
    let mut rhs = vec![0.0; n * columns.len()];
    for (i, (sources, _, d, _)) in per_vertex.iter().enumerate() {
        if sources.is_empty() {
            continue;
        }
        let k = sources.len() as f64;
        let d = d.max(options.min_distance);
        heat[i] = k * options.heat_weight / (d * d);
        let share = area[i] * heat[i] / k;
        for &s in sources {
            rhs[column_of[bones[s as usize].joint] * n + i] += share;
        }
    }
    if heat.iter().all(|&h| h == 0.0) {
        return Err(RigError::NoHeat);
    }

    let laplacian = cotangent_laplacian(positions, triangles);
    let sym = laplacian.symbolic();
    let values = laplacian.val();
    let mut entries = Vec::with_capacity(values.len() + n);
    for j in 0..n {
        for idx in sym.col_range(j) {
            entries.push(Triplet::new(sym.row_idx()[idx], j, values[idx]));
        }
    }
    entries.extend((0..n).map(|i| Triplet::new(i, i, area[i] * heat[i])));
    let matrix = SparseColMat::try_new_from_triplets(n, n, &entries)
        .map_err(|e| RigError::Factorization(format!("assembling the matrix: {e:?}")))?;
    let hidden_nearest = per_vertex.iter().filter(|v| v.3).count();
    let (sources, nearest): (Vec<Vec<u32>>, Vec<u32>) =
        per_vertex.into_iter().map(|(s, nr, _, _)| (s, nr)).unzip();
    Ok(HeatSystem {
        matrix,
        rhs,
        columns,
        heat,
        area,
        sources,
        nearest,
        hidden_nearest,
        visibility_seconds,
    })
}

/// The visibility test of the module docs.
struct Visibility<'a> {
    bvh: &'a TriangleBvh,
    face_normals: &'a [Vec3A],
    /// Blender: only hits on a triangle's front side count for the ray.
    front_only: bool,
    end_tolerance: f64,
    /// Metres; 0 for the strict ray test.
    tolerance: f64,
    /// 1, or -1 for an inside-out mesh, so `sign * signed_distance` is positive outside.
    sign: f64,
    /// Per bone: every point of it is inside the volume within the tolerance
    /// (checked once on samples, with their spacing as margin).
    bone_inside: Vec<bool>,
}

impl<'a> Visibility<'a> {
    fn new(
        mesh: &Mesh,
        bvh: &'a TriangleBvh,
        face_normals: &'a [Vec3A],
        bones: &[BoneSegment],
        options: &BoneHeatOptions,
        front_only: bool,
    ) -> Self {
        let extent = mesh.bounds().map_or(0.0, |(lo, hi)| {
            (0..3).map(|k| (hi[k] - lo[k]) as f64).fold(0.0, f64::max)
        });
        let volume: f64 = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| DVec3::from(mesh.positions[i as usize].map(f64::from)));
                a.dot(b.cross(c))
            })
            .sum();
        let mut t = Visibility {
            bvh,
            face_normals,
            front_only,
            end_tolerance: options.end_tolerance.clamp(0.0, 0.5),
            tolerance: options.outside_tolerance * extent,
            sign: if volume < 0.0 { -1.0 } else { 1.0 },
            bone_inside: Vec::new(),
        };
        if t.tolerance > 0.0 {
            t.bone_inside = bones
                .iter()
                .map(|b| {
                    const SAMPLES: usize = 64;
                    let margin = 0.5 * (b.b - b.a).length() / SAMPLES as f64;
                    (0..=SAMPLES).all(|k| {
                        let x = b.a + (b.b - b.a) * (k as f64 / SAMPLES as f64);
                        t.outside(x) + margin <= t.tolerance
                    })
                })
                .collect();
        }
        t
    }

    /// How far `x` is outside the surface (negative inside).
    fn outside(&self, x: DVec3) -> f64 {
        self.sign * self.bvh.signed_distance(x.as_vec3().to_array()) as f64
    }

    /// True when vertex `p` sees point `q` of bone `bone` (the vertex's `incident`
    /// triangles ignored by the ray).
    fn visible(&self, incident: &[u32], p: DVec3, q: DVec3, bone: usize) -> bool {
        let v = q - p;
        let len = v.length();
        if len <= 1e-12 {
            return true;
        }
        let tol = self.tolerance;
        if tol > 0.0 && !self.bone_inside[bone] && self.outside(q) > tol {
            return false;
        }
        let dir = (v / len).as_vec3();
        let max_t = (len * (1.0 - self.end_tolerance)) as f32;
        if max_t <= 0.0 {
            return true;
        }
        let d = Vec3A::from(dir);
        let hit = self
            .bvh
            .occluded(p.as_vec3().to_array(), dir.to_array(), max_t, |t| {
                !incident.contains(&t)
                    && (!self.front_only || self.face_normals[t as usize].dot(d) < -1e-5)
            });
        if !hit || tol <= 0.0 {
            return !hit;
        }
        // The path crosses the surface: visible if it never gets further out than
        // the tolerance, sampled every half tolerance or finer (at most 1024
        // samples), coarse to fine so that a hidden bone is usually found early.
        let steps = ((2.0 * len / tol).ceil() as usize)
            .clamp(2, 1024)
            .next_power_of_two();
        let mut stride = steps;
        while stride > 1 {
            let half = stride / 2;
            let mut k = half;
            while k < steps {
                if self.outside(p + v * (k as f64 / steps as f64)) > tol {
                    return false;
                }
                k += stride;
            }
            stride = half;
        }
        true
    }
}

/// Bone-heat weights for `mesh` (closed, connected, manifold, metres) and `bones`
/// (see the module docs), indexed by the `n_joints` skeleton joints.
pub fn bone_heat(
    mesh: &Mesh,
    bones: &[BoneSegment],
    n_joints: usize,
    options: &BoneHeatOptions,
) -> Result<SkinWeights, RigError> {
    Ok(bone_heat_detailed(mesh, bones, n_joints, options)?.weights)
}

/// [`bone_heat`] with its figures (timings, unheated and fallback vertices).
pub fn bone_heat_detailed(
    mesh: &Mesh,
    bones: &[BoneSegment],
    n_joints: usize,
    options: &BoneHeatOptions,
) -> Result<BoneHeat, RigError> {
    let t0 = Instant::now();
    let system = heat_system(mesh, bones, n_joints, options)?;
    let assemble = t0.elapsed().as_secs_f64() - system.visibility_seconds;
    let (x, factor, solve) = system.solve_timed()?;
    let t1 = Instant::now();
    let n = system.vertex_count();
    let limit = |w: f32| -> f32 {
        if options.weight_ramp {
            if w < BLENDER_LIMIT_END {
                0.0
            } else if w < BLENDER_LIMIT_START {
                (w - BLENDER_LIMIT_END) / (BLENDER_LIMIT_START - BLENDER_LIMIT_END)
                    * BLENDER_LIMIT_START
            } else {
                w
            }
        } else if w < options.min_weight {
            0.0
        } else {
            w
        }
    };
    let lists: Vec<(Vec<(u32, f32)>, bool)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut list: Vec<(u32, f32)> = system
                .columns
                .iter()
                .enumerate()
                .filter_map(|(c, &j)| {
                    let w = limit(x[c * n + i].clamp(0.0, 1.0) as f32);
                    (w > 0.0).then_some((j as u32, w))
                })
                .collect();
            let sum: f32 = list.iter().map(|e| e.1).sum();
            if sum > 0.0 && sum.is_finite() {
                for e in &mut list {
                    e.1 /= sum;
                }
                list.sort_unstable_by_key(|e| e.0);
                (list, false)
            } else {
                let j = bones[system.nearest[i] as usize].joint as u32;
                (vec![(j, 1.0)], true)
            }
        })
        .collect();
    let fallback_vertices = lists.iter().filter(|l| l.1).count();
    let lists: Vec<Vec<(u32, f32)>> = lists.into_iter().map(|l| l.0).collect();
    let stats = HeatStats {
        vertices: n,
        bones: bones.len(),
        columns: system.columns.len(),
        unheated_vertices: system.heat.iter().filter(|&&h| h == 0.0).count(),
        hidden_nearest_vertices: system.hidden_nearest,
        fallback_vertices,
        visibility_seconds: system.visibility_seconds,
        factor_seconds: assemble + factor,
        solve_seconds: solve + t1.elapsed().as_secs_f64(),
    };
    Ok(BoneHeat {
        weights: SkinWeights::from_lists(&lists),
        stats,
    })
}
