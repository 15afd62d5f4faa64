//! Retargeting a source motion onto the SMPL skeleton with a per-segment rest alignment.
//!
//! # Steps and decisions
//! 1. **Joints.** Every source name the [`JointMap`] uses must exist in the skeleton and the
//!    pelvis must be mapped, else [`DataError::Invalid`] naming the missing joints and the map.
//! 2. **Reference frames.** The map's `reference_frames` leading frames are dropped (cgspeed
//!    MotionBuilder CMU BVH: frame 0 is a T-pose). No frame left is an error.
//! 3. **Up axis**, first of: [`RetargetOptions::up`], the map's `up`, the file's `up`
//!    ([`SourceMotion::up`], e.g. ASF/AMC), else detected: the axis (Y or Z) along which the
//!    height (step 5) is larger. An up axis along which the height is not positive or under
//!    half of that along the other axis is an error (a lying-down rest pose means a wrong axis
//!    or map). With `C = UpAxis::to_smpl()`, offsets and positions become `C v`, rotations
//!    `C R Cᵀ`.
//! 4. **Unit** (metres per source unit), first of: [`RetargetOptions::unit_m`]
//!    ([`UnitSource::Given`]), the map's `unit_m` ([`UnitSource::Map`]), else detected
//!    ([`UnitSource::Detected`]) from the height `h` (source units): of metre, centimetre,
//!    millimetre, inch and the CMU unit (0.056444 m), those giving `h·u ∈ [1.3, 2.1]` m, the one
//!    closest to 1.6 m; if none, `u = 1.45 m / h`. **Plausibility:** a height outside
//!    [`REST_HEIGHT_RANGE_M`] (0.5–2.5 m) in that unit is an error naming the file, the height,
//!    the unit and where it came from: a wrong unit, or a rig whose zero-rotation pose is not a
//!    standing pose (the Bandai-Namco rig measures 0.06 m there, its spine lying along +X), is
//!    refused rather than turned into a wrong motion.
//! 5. **Height** = up-coordinate of the head's source joint (the highest joint if `Head` is
//!    unmapped) minus the lowest up-coordinate among the source joints and end sites of the
//!    foot chains (the subtrees of the joints mapped to the ankles and feet; the whole skeleton if
//!    none is mapped). For `"rest": "pose"` maps (the default) it is measured in the rest pose
//!    (every local rotation the identity); for `"rest": "auto"` maps, whose zero pose is not a
//!    standing pose, per frame of the motion, and the [`MOTION_HEIGHT_QUANTILE`] quantile over
//!    the frames kept is used (a person standing for part of the clip).
//! 6. **Rest alignment** `A[j]` per SMPL joint `j` mapped to source joint `s(j)`, by the map's
//!    [`RestRule`]: `"pose"`, from the zero-rotation pose, as below; `"auto"`, estimated from the
//!    motion ([`crate::pipeline::auto_rest`]). Then, in this order: the map's stored
//!    `rest_alignment_deg` replace `A[j]` of the joints they list; the map's
//!    `alignment_offsets_deg` `Q[j]` are right-multiplied, `A[j] ← A[j] · Q[j]` (a constant
//!    rotation in the SMPL joint's own frame: what a convention's figure differs by from the
//!    reference import of the same take, see `docs/decisions.md`, "Corpus conventions").
//!
//!    **Pose rule.** Pairs of rest directions `(d_smpl, d_src)` from `j` to its SMPL children `c`
//!    (SMPL rest joints of `opts.body`) and from `s(j)` to `s(c)` (source rest pose, SMPL axes).
//!    A child mapped to null or to `s(j)` itself is looked through: its own children are used
//!    instead. When no pair is found, `j` has exactly one SMPL child and `s(j)` has no joint
//!    children, the End Site of `s(j)` gives the source direction (the natural child of a leaf).
//!    Zero-length directions are skipped. `A[j]` = the rotation taking the (unit) SMPL
//!    directions to the source directions ([`kabsch`]; with directions spanning one dimension,
//!    the smallest rotation of the first pair). A joint without any pair takes `A[parent(j)]`
//!    (identity for the pelvis), so its local rotation is the identity in the rest pose. This
//!    aligns the limbs (hips, knees, ankles, feet, shoulders, elbows, wrists, hands); three
//!    groups are not aligned by direction:
//!
//!    - **Pelvis: heading only**, the rotation about the vertical taking SMPL's R_Hip → L_Hip
//!      line to the source's (through the joints mapped to the hips; identity when either hip is
//!      unmapped), no pitch or roll. The directions from the pelvis to the hips differ in their
//!      vertical part from rig to rig (the cgspeed DAZ thighs hang from `lButtock`/`rButtock`,
//!      2.6 cm *above* `hip`; SMPL's hips sit 9 cm below its pelvis), and a Kabsch fit of them
//!      pitched the DAZ pelvis by 45° against the ASF/AMC import of the same take. The zero
//!      pose of a standing rig has an upright pelvis.
//!    - **Torso chain.** SMPL `Spine1`, `Spine2`, `Spine3`, `Neck` and `Head` take
//!      `A[parent(j)]`. Their segments are short and curved differently in every skeleton
//!      (SMPL's `Spine2 → Spine3` leans 25° forward; the cgspeed CMU BVH gives the thorax no
//!      length at all), so matching their directions would bake constant rotations of up to 25°
//!      into the targets, differently per file format of the same take. With the parent's
//!      alignment, an upright source spine gives SMPL's own upright spine.
//!    - **Collars.** SMPL `L_Collar` and `R_Collar` take `A[Spine3]`: the clavicle directions of
//!      one take differ by 29° between its CMU ASF (14° up) and its DAZ figure (12° down), while
//!      the two zero poses agree (0.3°).
//! 7. **Rotations.** `R_smpl_global[j](t) = C R_src_global[s(j)](t) Cᵀ · A[j]`; for SMPL joints
//!    mapped to null, the global rotation of the SMPL parent (local identity).
//! 8. **Positions.** Pelvis world position = world position of `s(Pelvis)`, times the unit, in
//!    SMPL axes. The other joints follow by FK on the SMPL skeleton of `opts.body` (the result's
//!    [`Motion::skeleton`]); source bone lengths are not kept.
//! 9. The frame rate is kept ([`crate::pipeline::resample::to_target_fps`] makes it 60 Hz).

use crate::pipeline::auto_rest;
use crate::pipeline::jointmap::{CMU_UNIT_M, JointMap, RestRule};
use crate::{DataError, Result, SourceMotion, SourceSkeleton, UpAxis};
use aagc_body::fk::Pose;
use aagc_body::rotation::{axis_angle_to_matrix, kabsch, rotation_between};
use aagc_body::skeleton::{NUM_JOINTS, PARENTS, children};
use aagc_body::{Body, Mat3, Motion, Skeleton, Vec3};

/// Options of [`retarget`].
#[derive(Clone, Debug, Default)]
pub struct RetargetOptions {
    /// The SMPL body the motion is put on.
    pub body: Body,
    /// Metres per source unit; overrides the map's and the detected unit.
    pub unit_m: Option<f64>,
    /// The source's up axis; overrides the map's, the file's and the detected one.
    pub up: Option<UpAxis>,
}

/// Where the unit of a retargeting came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnitSource {
    /// [`RetargetOptions::unit_m`].
    Given,
    /// [`JointMap::unit_m`].
    Map,
    /// Detected from the rest height (see the module doc).
    Detected,
}

/// What [`retarget`] decided, for logs and manifests.
#[derive(Clone, Debug, PartialEq)]
pub struct RetargetReport {
    /// The source's up axis used.
    pub up: UpAxis,
    /// Metres per source unit used.
    pub unit_m: f64,
    /// Where `unit_m` came from.
    pub unit_source: UnitSource,
    /// Leading reference frames dropped.
    pub reference_frames_dropped: usize,
    /// Height of the source (head to lowest foot point, in the rest pose or, for `"rest":
    /// "auto"`, over the motion; module doc, step 5), metres.
    pub source_height_m: f64,
    /// How the rest alignment was found, one line for the manifest notes (module doc, step 6).
    pub alignment: String,
}

/// The unit candidates of the detection, metres per unit.
pub const UNIT_CANDIDATES_M: [(&str, f64); 5] = [
    ("metre", 1.0),
    ("centimetre", 0.01),
    ("millimetre", 0.001),
    ("inch", 0.0254),
    ("CMU unit", CMU_UNIT_M),
];
/// Plausible rest heights (head joint to lowest foot point) of a person, metres.
pub const HUMAN_HEIGHT_RANGE_M: (f64, f64) = (1.3, 2.1);
/// Preferred rest height among several plausible units, metres.
pub const PREFERRED_HEIGHT_M: f64 = 1.6;
/// Rest height assumed when no unit candidate is plausible, metres.
pub const FALLBACK_HEIGHT_M: f64 = 1.45;
/// Heights (head joint to lowest foot point, module doc step 5) accepted in the unit used,
/// metres: looser than [`HUMAN_HEIGHT_RANGE_M`] (children, splayed legs: CMU subject 131
/// measures 1.28 m), far from a wrong unit (×0.01 or ×100) or a lying zero pose (0.06 m).
pub const REST_HEIGHT_RANGE_M: (f64, f64) = (0.5, 2.5);
/// `"rest": "auto"` maps: the quantile over frames of the per-frame height used as the height.
pub const MOTION_HEIGHT_QUANTILE: f64 = 0.9;

/// The rest height along the up axis used must be at least this fraction of the height along
/// the other candidate axis (else the up axis or the map is wrong: the body would lie down).
const MIN_UP_HEIGHT_RATIO: f64 = 0.5;
/// A direction shorter than this fraction of the rest height is treated as zero.
const MIN_DIRECTION_REL: f64 = 1e-9;

/// The unit (metres per source unit) detected from a rest height `h` in source units (module
/// doc, step 4). `None` when `h` is not positive and finite.
pub fn detect_unit(h: f64) -> Option<f64> {
    if !(h.is_finite() && h > 0.0) {
        return None;
    }
    let (lo, hi) = HUMAN_HEIGHT_RANGE_M;
    let best = UNIT_CANDIDATES_M
        .iter()
        .map(|(_, u)| *u)
        .filter(|u| (lo..=hi).contains(&(h * u)))
        .min_by(|a, b| {
            let da = (h * a - PREFERRED_HEIGHT_M).abs();
            let db = (h * b - PREFERRED_HEIGHT_M).abs();
            da.total_cmp(&db)
        });
    Some(best.unwrap_or(FALLBACK_HEIGHT_M / h))
}

/// Rest-pose points of the source: joint positions and end-site positions (source units, axes).
struct RestPoints {
    joints: Vec<Vec3>,
    ends: Vec<Option<Vec3>>,
}

impl RestPoints {
    fn new(s: &SourceSkeleton) -> Self {
        let joints = s.rest_positions();
        let ends = s
            .end_sites
            .iter()
            .zip(&joints)
            .map(|(e, p)| e.map(|e| p + e))
            .collect();
        RestPoints { joints, ends }
    }
}

/// `true` when `k` is `root` or below it.
fn in_subtree(s: &SourceSkeleton, mut k: usize, root: usize) -> bool {
    loop {
        if k == root {
            return true;
        }
        match s.parents[k] {
            Some(p) => k = p,
            None => return false,
        }
    }
}

/// Head point and foot points of the rest pose (source units and axes).
fn head_and_feet(
    s: &SourceSkeleton,
    idx: &[Option<usize>; NUM_JOINTS],
    up: usize,
) -> (Vec3, Vec<Vec3>) {
    let pts = RestPoints::new(s);
    let head = match idx[15] {
        Some(h) => pts.joints[h],
        None => pts
            .joints
            .iter()
            .copied()
            .max_by(|a, b| a[up].total_cmp(&b[up]))
            .unwrap_or_default(),
    };
    let roots: Vec<usize> = [7, 8, 10, 11].iter().filter_map(|&j| idx[j]).collect();
    let mut feet = Vec::new();
    for k in 0..s.len() {
        if roots.is_empty() || roots.iter().any(|&r| in_subtree(s, k, r)) {
            feet.push(pts.joints[k]);
            if let Some(e) = pts.ends[k] {
                feet.push(e);
            }
        }
    }
    (head, feet)
}

/// Rest height along axis `up` (0, 1, 2) in source units (module doc, step 5).
fn rest_height_along(s: &SourceSkeleton, idx: &[Option<usize>; NUM_JOINTS], up: usize) -> f64 {
    let (head, feet) = head_and_feet(s, idx, up);
    let low = feet.iter().map(|p| p[up]).fold(f64::INFINITY, f64::min);
    head[up] - low
}

/// The points of one frame the height is measured on: the head point and the foot-chain joints
/// and end sites (as [`head_and_feet`], posed), source units and axes.
struct HeightPoints {
    /// Head source joint, or `None`: the highest joint.
    head: Option<usize>,
    /// Foot-chain joints.
    feet: Vec<usize>,
}

impl HeightPoints {
    fn new(s: &SourceSkeleton, idx: &[Option<usize>; NUM_JOINTS]) -> Self {
        let roots: Vec<usize> = [7, 8, 10, 11].iter().filter_map(|&j| idx[j]).collect();
        let feet = (0..s.len())
            .filter(|&k| roots.is_empty() || roots.iter().any(|&r| in_subtree(s, k, r)))
            .collect();
        HeightPoints {
            head: idx[15],
            feet,
        }
    }

    /// Height of one posed frame along axis `up` (positions and globals of the frame).
    fn height(&self, s: &SourceSkeleton, p: &[Vec3], g: &[Mat3], up: usize) -> f64 {
        let head = match self.head {
            Some(h) => p[h][up],
            None => p.iter().map(|v| v[up]).fold(f64::NEG_INFINITY, f64::max),
        };
        let mut low = f64::INFINITY;
        for &k in &self.feet {
            low = low.min(p[k][up]);
            if let Some(e) = s.end_sites[k] {
                low = low.min((p[k] + g[k] * e)[up]);
            }
        }
        head - low
    }
}

/// The [`MOTION_HEIGHT_QUANTILE`] quantile over `frames` of the per-frame height along `up`
/// (source units; module doc, step 5).
fn motion_height_along(
    src: &SourceMotion,
    pts: &HeightPoints,
    frames: &[(Vec<Vec3>, Vec<Mat3>)],
    up: usize,
) -> f64 {
    let mut h: Vec<f64> = frames
        .iter()
        .map(|(p, g)| pts.height(&src.skeleton, p, g, up))
        .collect();
    h.sort_by(f64::total_cmp);
    let k = ((h.len() as f64 - 1.0) * MOTION_HEIGHT_QUANTILE).round() as usize;
    h.get(k).copied().unwrap_or(f64::NAN)
}

fn axis_of(up: UpAxis) -> usize {
    match up {
        UpAxis::Y => 1,
        UpAxis::Z => 2,
    }
}

/// The source joint index of each SMPL joint, or an error naming the missing joints.
fn resolve(src: &SourceMotion, map: &JointMap) -> Result<[Option<usize>; NUM_JOINTS]> {
    let missing = map.missing_in(&src.skeleton);
    if !missing.is_empty() {
        return Err(DataError::invalid(
            &src.path,
            format!(
                "joint map `{}`: source joint(s) {} not in the skeleton",
                map.name,
                missing
                    .iter()
                    .map(|n| format!("`{n}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    if map.map[0].is_none() {
        return Err(DataError::invalid(
            &src.path,
            format!("joint map `{}` does not map the Pelvis", map.name),
        ));
    }
    Ok(std::array::from_fn(|j| {
        map.map[j].as_deref().and_then(|n| src.skeleton.index(n))
    }))
}

/// The detected up axis of a source skeleton under a map: the axis (Y or Z) along which the
/// head is farthest above the lowest foot point in the rest pose. Errors as [`retarget`].
pub fn detect_up(src: &SourceMotion, map: &JointMap) -> Result<UpAxis> {
    let idx = resolve(src, map)?;
    Ok(detect_up_idx(&src.skeleton, &idx))
}

fn detect_up_idx(s: &SourceSkeleton, idx: &[Option<usize>; NUM_JOINTS]) -> UpAxis {
    let hy = rest_height_along(s, idx, 1);
    let hz = rest_height_along(s, idx, 2);
    if hz > hy { UpAxis::Z } else { UpAxis::Y }
}

/// SMPL Spine1, Spine2, Spine3, Neck and Head: aligned with their parent, not by direction
/// (module doc, step 6).
const TORSO_CHAIN: [usize; 5] = [3, 6, 9, 12, 15];
/// SMPL L_Collar and R_Collar: aligned with Spine3, their parent (module doc, step 6).
const COLLARS: [usize; 2] = [13, 14];

/// The rotation about +Y taking the horizontal part of `from` to that of `to` (identity when
/// either is not longer than `min_len`).
fn heading_between(from: Vec3, to: Vec3, min_len: f64) -> Mat3 {
    let f = Vec3::new(from.x, 0.0, from.z);
    let t = Vec3::new(to.x, 0.0, to.z);
    if f.norm() <= min_len || t.norm() <= min_len {
        return Mat3::identity();
    }
    rotation_between(&f, &t)
}

/// The rest alignments `A[j]` (module doc, step 6); `src_rest`/`src_end` in SMPL axes, metres.
fn rest_alignment(
    s: &SourceSkeleton,
    idx: &[Option<usize>; NUM_JOINTS],
    src_rest: &[Vec3],
    src_end: &[Option<Vec3>],
    smpl_rest: &[Vec3; NUM_JOINTS],
    min_len: f64,
) -> [Mat3; NUM_JOINTS] {
    let mut a = [Mat3::identity(); NUM_JOINTS];
    for j in 0..NUM_JOINTS {
        let inherited = PARENTS[j].map_or_else(Mat3::identity, |p| a[p]);
        let Some(sj) = idx[j] else {
            a[j] = inherited;
            continue;
        };
        if TORSO_CHAIN.contains(&j) || COLLARS.contains(&j) {
            a[j] = inherited;
            continue;
        }
        if j == 0 {
            // Heading only, from the R_Hip → L_Hip line of the mapped thigh joints.
            a[j] = match (idx[1], idx[2]) {
                (Some(l), Some(r)) => heading_between(
                    smpl_rest[1] - smpl_rest[2],
                    src_rest[l] - src_rest[r],
                    min_len,
                ),
                _ => Mat3::identity(),
            };
            continue;
        }
        // (SMPL direction, source direction) pairs.
        let mut pairs: Vec<(Vec3, Vec3)> = Vec::new();
        // Children, looking through those mapped to null or to the same source joint.
        let mut queue: Vec<usize> = children(j).collect();
        while let Some(c) = queue.pop() {
            match idx[c] {
                Some(sc) if sc != sj => {
                    pairs.push((smpl_rest[c] - smpl_rest[j], src_rest[sc] - src_rest[sj]));
                }
                _ => queue.extend(children(c)),
            }
        }
        pairs.retain(|(ds, dr)| ds.norm() > min_len && dr.norm() > min_len);
        if pairs.is_empty() {
            let smpl_children: Vec<usize> = children(j).collect();
            let src_has_children = s.parents.contains(&Some(sj));
            if let ([c], false, Some(e)) = (smpl_children.as_slice(), src_has_children, src_end[sj])
            {
                pairs.push((smpl_rest[*c] - smpl_rest[j], e - src_rest[sj]));
                pairs.retain(|(ds, dr)| ds.norm() > min_len && dr.norm() > min_len);
            }
        }
        a[j] = if pairs.is_empty() {
            inherited
        } else {
            let d_smpl: Vec<Vec3> = pairs.iter().map(|(d, _)| d.normalize()).collect();
            let d_src: Vec<Vec3> = pairs.iter().map(|(_, d)| d.normalize()).collect();
            kabsch(&d_smpl, &d_src, &vec![1.0; d_smpl.len()])
        };
    }
    a
}

/// Retargets `src` onto the SMPL skeleton of `opts.body` with a per-segment rest alignment
/// (module doc). The result is in SMPL axes and metres, at the source frame rate, with
/// `T − reference_frames` frames; the report says which up axis and unit were used.
///
/// # Errors
/// [`DataError::Invalid`] when the map uses source joints the skeleton lacks (all are named),
/// does not map the pelvis, no frame is left after the reference frames, the given unit is not
/// positive, the height cannot be measured, or it is not a person's in the unit used
/// ([`REST_HEIGHT_RANGE_M`]; module doc, step 4).
pub fn retarget(
    src: &SourceMotion,
    map: &JointMap,
    opts: &RetargetOptions,
) -> Result<(Motion, RetargetReport)> {
    let idx = resolve(src, map)?;
    let s = &src.skeleton;
    let drop = map.reference_frames;
    if src.frames() <= drop {
        return Err(DataError::invalid(
            &src.path,
            format!(
                "{} frame(s), none left after dropping the {drop} reference frame(s) of joint \
                 map `{}`",
                src.frames(),
                map.name
            ),
        ));
    }
    let auto = map.rest == RestRule::Auto;
    // `"rest": "auto"`: the height is measured on the posed frames kept (module doc, step 5).
    let posed: Vec<(Vec<Vec3>, Vec<Mat3>)> = if auto {
        (drop..src.frames())
            .map(|t| (src.positions(t), src.global(t)))
            .collect()
    } else {
        Vec::new()
    };
    let height_pts = HeightPoints::new(s, &idx);
    let height_along = |axis: usize| {
        if auto {
            motion_height_along(src, &height_pts, &posed, axis)
        } else {
            rest_height_along(s, &idx, axis)
        }
    };
    let up = match opts.up.or(map.up).or(src.up) {
        Some(u) => u,
        None if height_along(2) > height_along(1) => UpAxis::Z,
        None => UpAxis::Y,
    };
    let height = height_along(axis_of(up));
    let other = match up {
        UpAxis::Y => height_along(2),
        UpAxis::Z => height_along(1),
    };
    let pose_word = if auto { "motion" } else { "rest pose" };
    if !(height.is_finite() && height > 0.0 && height >= MIN_UP_HEIGHT_RATIO * other) {
        return Err(DataError::invalid(
            &src.path,
            format!(
                "{pose_word}: the head is not above the feet along {up:?} (height {height} \
                 source units, {other} along the other axis); wrong up axis or joint map `{}`?",
                map.name
            ),
        ));
    }
    let (unit_m, unit_source) = match (opts.unit_m, map.unit_m) {
        (Some(u), _) => (u, UnitSource::Given),
        (None, Some(u)) => (u, UnitSource::Map),
        (None, None) => (
            detect_unit(height).unwrap_or(f64::NAN),
            UnitSource::Detected,
        ),
    };
    if !(unit_m.is_finite() && unit_m > 0.0) {
        return Err(DataError::invalid(
            &src.path,
            format!("unit {unit_m} m per source unit is not positive"),
        ));
    }
    let height_m = height * unit_m;
    let (lo, hi) = REST_HEIGHT_RANGE_M;
    if !(lo..=hi).contains(&height_m) {
        let unit_from = match unit_source {
            UnitSource::Given => "given".to_string(),
            UnitSource::Map => format!("from joint map `{}`", map.name),
            UnitSource::Detected => "detected".to_string(),
        };
        let hint = if auto {
            "a wrong unit or up axis"
        } else {
            "a wrong unit, or a rig whose zero-rotation pose is not a standing pose (then give \
             its joint map \"rest\": \"auto\")"
        };
        return Err(DataError::invalid(
            &src.path,
            format!(
                "{pose_word} height {height_m:.2} m (head to lowest foot point, {height:.4} \
                 source units × unit {unit_m} m {unit_from}) is not a standing person's \
                 ({lo}–{hi} m): {hint}"
            ),
        ));
    }

    let c = up.to_smpl();
    let ct = c.transpose();
    let skeleton = Skeleton::smpl(opts.body);
    let mapped: Vec<usize> = (0..NUM_JOINTS).filter(|&j| idx[j].is_some()).collect();
    let stored = mapped
        .iter()
        .filter(|&&j| map.rest_alignment_deg[j].is_some())
        .count();
    let (mut a, mut alignment) = match map.rest {
        RestRule::Pose => {
            let pts = RestPoints::new(s);
            let src_rest: Vec<Vec3> = pts.joints.iter().map(|p| c * p * unit_m).collect();
            let src_end: Vec<Option<Vec3>> =
                pts.ends.iter().map(|e| e.map(|e| c * e * unit_m)).collect();
            let a = rest_alignment(
                s,
                &idx,
                &src_rest,
                &src_end,
                &skeleton.rest_joints,
                MIN_DIRECTION_REL * height * unit_m,
            );
            (a, "rest alignment from the zero-rotation pose".to_string())
        }
        RestRule::Auto if stored == mapped.len() => (
            [Mat3::identity(); NUM_JOINTS],
            format!("rest alignment stored in joint map `{}`", map.name),
        ),
        RestRule::Auto => {
            let g: Vec<Vec<Mat3>> = posed
                .iter()
                .map(|(_, g)| g.iter().map(|r| c * r * ct).collect())
                .collect();
            let p: Vec<Vec<Vec3>> = posed
                .iter()
                .map(|(p, _)| p.iter().map(|v| c * v * unit_m).collect())
                .collect();
            let ends: Vec<Option<Vec3>> = s.end_sites.iter().map(|e| e.map(|e| c * e)).collect();
            let est = auto_rest::estimate(&g, &p, &idx, &ends, &skeleton.rest_joints);
            (
                est.alignment,
                format!(
                    "rest alignment estimated from the motion ({} of {} frames upright)",
                    est.torso_frames, est.frames
                ),
            )
        }
    };
    let deg = |v: Vec3| axis_angle_to_matrix(v * (std::f64::consts::PI / 180.0));
    for &j in &mapped {
        if let Some(v) = map.rest_alignment_deg[j] {
            a[j] = deg(v);
        }
    }
    if stored > 0 && stored < mapped.len() {
        alignment.push_str(&format!(", {stored} joint(s) stored in the map"));
    }
    let mut offsets = 0;
    for &j in &mapped {
        if let Some(v) = map.alignment_offsets_deg[j] {
            a[j] *= deg(v);
            offsets += 1;
        }
    }
    if offsets > 0 {
        alignment.push_str(&format!(", {offsets} alignment offset(s)"));
    }

    let Some(pelvis_src) = idx[0] else {
        return Err(DataError::invalid(&src.path, "the pelvis is not mapped"));
    };
    let n = src.frames() - drop;
    let mut pelvis = Vec::with_capacity(n);
    let mut global: Vec<Pose> = Vec::with_capacity(n);
    for t in drop..src.frames() {
        let g_src = src.global(t);
        let p_src = src.positions(t);
        pelvis.push(c * p_src[pelvis_src] * unit_m);
        let mut g = [Mat3::identity(); NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            g[j] = match (idx[j], PARENTS[j]) {
                (Some(k), _) => c * g_src[k] * ct * a[j],
                (None, Some(p)) => g[p],
                (None, None) => Mat3::identity(),
            };
        }
        global.push(g);
    }
    let report = RetargetReport {
        up,
        unit_m,
        unit_source,
        reference_frames_dropped: drop,
        source_height_m: height_m,
        alignment,
    };
    let motion = Motion {
        fps: src.fps,
        skeleton,
        pelvis,
        global,
    };
    Ok((motion, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::{axis_angle_to_matrix, geodesic_angle, is_rotation};
    use aagc_body::skeleton::JOINT_NAMES;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::path::{Path, PathBuf};

    /// Exact paths (only rounding of a few matrix products).
    const ROT_TOL: f64 = 1e-9;
    const POS_TOL_M: f64 = 1e-9;
    /// momask offsets are SMPL neutral offsets rounded to 6 decimals (≤ 6.4e-7 m off on bones
    /// ≥ 5.3 cm): each alignment is ≤ 1.2e-5 rad from the identity, a local rotation involves
    /// two of them.
    const MOMASK_ROT_TOL_RAD: f64 = 5e-5;
    /// ≤ 1.2e-5 rad on chains of ≤ 1 m plus ≤ 8 rounded offsets.
    const MOMASK_POS_TOL_M: f64 = 5e-5;
    /// A loose sanity range for a rest height (head joint to lowest foot point, splayed legs
    /// included), wider than the detection range: CMU subject 131 measures 1.28 m.
    const PLAUSIBLE_HEIGHT_M: (f64, f64) = (1.0, 2.2);
    /// Limb directions of single-child segments are aligned exactly (smallest rotation).
    const LIMB_DIR_TOL_RAD: f64 = 1e-9;

    fn identity_map() -> JointMap {
        JointMap::new(
            "smpl_identity",
            std::array::from_fn(|j| Some(JOINT_NAMES[j].to_string())),
        )
    }

    /// A source motion that is the SMPL neutral skeleton with random local rotations.
    fn smpl_source(frames: usize, seed: u64) -> SourceMotion {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let skel = Skeleton::smpl(Body::Neutral);
        let mut local = Vec::new();
        let mut root_pos = Vec::new();
        for _ in 0..frames {
            local.push(
                (0..NUM_JOINTS)
                    .map(|_| {
                        let v = Vec3::new(
                            rng.random_range(-1.0..1.0),
                            rng.random_range(-1.0..1.0),
                            rng.random_range(-1.0..1.0),
                        );
                        axis_angle_to_matrix(v * 1.5)
                    })
                    .collect(),
            );
            root_pos.push(Vec3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(0.5..1.5),
                rng.random_range(-2.0..2.0),
            ));
        }
        SourceMotion {
            path: PathBuf::from("smpl.bvh"),
            format: "test",
            skeleton: SourceSkeleton {
                names: JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
                parents: PARENTS.to_vec(),
                offsets: skel.offsets().to_vec(),
                end_sites: vec![None; NUM_JOINTS],
            },
            fps: 60.0,
            root_pos,
            local,
            up: None,
        }
    }

    /// The same motion with every vector `v → M v` and rotation `R → M R Mᵀ`, lengths × `scale`.
    fn transformed(src: &SourceMotion, m: Mat3, scale: f64) -> SourceMotion {
        let mut out = src.clone();
        for o in &mut out.skeleton.offsets {
            *o = m * *o * scale;
        }
        for p in &mut out.root_pos {
            *p = m * *p * scale;
        }
        for f in &mut out.local {
            for r in f.iter_mut() {
                *r = m * *r * m.transpose();
            }
        }
        out
    }

    fn assert_same_as_source(src: &SourceMotion, m: &Motion, tag: &str) {
        assert_eq!(m.frames(), src.frames());
        let pos = m.joint_positions();
        for t in 0..src.frames() {
            let g = src.global(t);
            let p = src.positions(t);
            for j in 0..NUM_JOINTS {
                assert!(
                    (m.global[t][j] - g[j]).amax() < ROT_TOL,
                    "{tag}: frame {t} joint {j}: {}",
                    (m.global[t][j] - g[j]).amax()
                );
                assert!(
                    (pos[t][j] - p[j]).amax() < POS_TOL_M,
                    "{tag}: frame {t} joint {j}"
                );
            }
        }
    }

    #[test]
    fn the_smpl_skeleton_retargets_to_itself() {
        let src = smpl_source(20, 1);
        let (m, rep) = retarget(&src, &identity_map(), &RetargetOptions::default()).unwrap();
        assert_same_as_source(&src, &m, "identity");
        assert_eq!(rep.up, UpAxis::Y);
        assert_eq!((rep.unit_m, rep.unit_source), (1.0, UnitSource::Detected));
        assert_eq!(rep.reference_frames_dropped, 0);
        let h = Skeleton::smpl(Body::Neutral).rest_height();
        assert!(
            (rep.source_height_m - h).abs() < POS_TOL_M,
            "{} vs {h}",
            rep.source_height_m
        );
        assert!(m.validate().is_ok());
        assert_eq!(m.fps, 60.0);
    }

    #[test]
    fn a_z_up_copy_retargets_to_the_same_motion() {
        let src = smpl_source(20, 2);
        let c = UpAxis::Z.to_smpl();
        let zup = transformed(&src, c.transpose(), 1.0);
        // Detected, from the map, and given.
        let mut map = identity_map();
        let (m, rep) = retarget(&zup, &map, &RetargetOptions::default()).unwrap();
        assert_eq!(rep.up, UpAxis::Z);
        assert_same_as_source(&src, &m, "z-up detected");
        map.up = Some(UpAxis::Z);
        let (m, _) = retarget(&zup, &map, &RetargetOptions::default()).unwrap();
        assert_same_as_source(&src, &m, "z-up from the map");
        // The option overrides the map (which says Z): forcing Y on the Y-up original works;
        // forcing Y on the Z-up copy measures the rest height along the copy's −front axis
        // (~6 cm, against ~1.5 m along its Z): an error, not a lying-down body.
        let opts = RetargetOptions {
            up: Some(UpAxis::Y),
            ..Default::default()
        };
        let (m, rep) = retarget(&src, &map, &opts).unwrap();
        assert_eq!(rep.up, UpAxis::Y);
        assert_same_as_source(&src, &m, "y forced");
        match retarget(&zup, &map, &opts) {
            Err(DataError::Invalid { msg, .. }) => assert!(msg.contains("not above"), "{msg}"),
            other => panic!("expected an error, got {other:?}"),
        }
    }

    #[test]
    fn scaled_offsets_with_the_matching_unit_give_the_same_motion() {
        let src = smpl_source(10, 3);
        let cm = transformed(&src, Mat3::identity(), 100.0);
        let opts = RetargetOptions {
            unit_m: Some(0.01),
            ..Default::default()
        };
        let (m, rep) = retarget(&cm, &identity_map(), &opts).unwrap();
        assert_eq!(rep.unit_source, UnitSource::Given);
        assert_same_as_source(&src, &m, "cm given");
        // Detected: centimetres are the only plausible candidate.
        let (m, rep) = retarget(&cm, &identity_map(), &RetargetOptions::default()).unwrap();
        assert_eq!((rep.unit_m, rep.unit_source), (0.01, UnitSource::Detected));
        assert_same_as_source(&src, &m, "cm detected");
        // From the map.
        let mut map = identity_map();
        map.unit_m = Some(0.01);
        let (_, rep) = retarget(&cm, &map, &RetargetOptions::default()).unwrap();
        assert_eq!(rep.unit_source, UnitSource::Map);
    }

    #[test]
    fn unit_detection_table() {
        let smpl_h = 1.5;
        // (height in source units, expected unit).
        let cases = [
            (smpl_h, 1.0),
            (smpl_h * 100.0, 0.01),
            (smpl_h * 1000.0, 0.001),
            (1.7 / 0.0254, 0.0254),
            (1.55 / CMU_UNIT_M, CMU_UNIT_M),
            // 0.9 m in metres, or 2.25 m in … none plausible: 1.45 / h.
            (0.9, 1.45 / 0.9),
            (40.0, 1.45 / 40.0),
        ];
        for (h, want) in cases {
            let u = detect_unit(h).unwrap();
            assert!(
                (u - want).abs() < 1e-12 * want,
                "height {h}: unit {u}, want {want}"
            );
        }
        // 1.6 m and ~1.1 m ... 1.45/0.0254 in: inch gives 1.45 m, CMU 3.2 m: inch.
        assert_eq!(detect_unit(1.45 / 0.0254), Some(0.0254));
        assert_eq!(detect_unit(0.0), None);
        assert_eq!(detect_unit(f64::NAN), None);
    }

    #[test]
    fn missing_source_joints_are_named() {
        let src = smpl_source(2, 4);
        let mut map = identity_map();
        map.name = "mine".into();
        map.map[4] = Some("LeftKneeX".into());
        map.map[5] = Some("RightKneeX".into());
        let e = retarget(&src, &map, &RetargetOptions::default()).unwrap_err();
        let DataError::Invalid { path, msg } = &e else {
            panic!("{e:?}")
        };
        assert_eq!(path, Path::new("smpl.bvh"));
        for part in ["`mine`", "`LeftKneeX`", "`RightKneeX`"] {
            assert!(msg.contains(part), "{msg}");
        }
        let mut map = identity_map();
        map.map[0] = None;
        assert!(matches!(
            retarget(&src, &map, &RetargetOptions::default()),
            Err(DataError::Invalid { .. })
        ));
        let mut map = identity_map();
        map.reference_frames = 2;
        assert!(matches!(
            retarget(&src, &map, &RetargetOptions::default()),
            Err(DataError::Invalid { .. })
        ));
        let opts = RetargetOptions {
            unit_m: Some(-1.0),
            ..Default::default()
        };
        assert!(matches!(
            retarget(&src, &identity_map(), &opts),
            Err(DataError::Invalid { .. })
        ));
    }

    /// The pose rule's three exceptions, on an SMPL-shaped source facing +X whose hips sit
    /// 3 cm above its pelvis (as the DAZ thighs do) and whose clavicles point 20° up: the pelvis
    /// takes the 90° heading only (no pitch from the raised hips), the torso and collars inherit
    /// it, the limbs still follow their bones.
    #[test]
    fn pelvis_takes_the_heading_only_and_torso_and_collars_inherit_it() {
        let mut src = smpl_source(3, 6);
        let turn = axis_angle_to_matrix(Vec3::y() * std::f64::consts::FRAC_PI_2);
        src = transformed(&src, turn, 1.0);
        for j in [1, 2] {
            src.skeleton.offsets[j] += Vec3::new(0.0, 0.12, 0.0);
        }
        for j in [16, 17] {
            let o = src.skeleton.offsets[j];
            src.skeleton.offsets[j] = axis_angle_to_matrix(turn * Vec3::z() * 0.35) * o;
        }
        let (m, _) = retarget(&src, &identity_map(), &RetargetOptions::default()).unwrap();
        for t in 0..3 {
            let g = src.global(t);
            // A = turn for the pelvis and everything inheriting from it.
            for j in [0, 3, 6, 9, 12, 13, 14, 15] {
                let want = g[j] * turn;
                assert!(
                    (m.global[t][j] - want).amax() < ROT_TOL,
                    "frame {t} joint {j}"
                );
            }
        }
    }

    /// Stored rest alignments replace the rule's, offsets right-multiply, and only for the
    /// joints listed.
    #[test]
    fn stored_alignments_replace_and_offsets_right_multiply() {
        let src = smpl_source(4, 7);
        let (plain, rep) = retarget(&src, &identity_map(), &RetargetOptions::default()).unwrap();
        assert_eq!(rep.alignment, "rest alignment from the zero-rotation pose");
        let mut map = identity_map();
        let stored = Vec3::new(10.0, -20.0, 30.0);
        let offset = Vec3::new(-16.1, 0.1, -0.5);
        map.rest_alignment_deg[18] = Some(stored);
        map.alignment_offsets_deg[12] = Some(offset);
        map.alignment_offsets_deg[18] = Some(offset);
        let (m, rep) = retarget(&src, &map, &RetargetOptions::default()).unwrap();
        assert_eq!(
            rep.alignment,
            "rest alignment from the zero-rotation pose, 1 joint(s) stored in the map, 2 \
             alignment offset(s)"
        );
        let deg = |v: Vec3| axis_angle_to_matrix(v.map(f64::to_radians));
        for t in 0..4 {
            let g = src.global(t);
            for j in 0..NUM_JOINTS {
                let want = match j {
                    12 => plain.global[t][12] * deg(offset),
                    18 => g[18] * deg(stored) * deg(offset),
                    _ => plain.global[t][j],
                };
                assert!(
                    (m.global[t][j] - want).amax() < ROT_TOL,
                    "frame {t} joint {j}"
                );
            }
        }
    }

    /// A height that is not a person's in the unit used is an error naming the file, the height
    /// and the unit's source; the detected unit never is.
    #[test]
    fn an_implausible_height_is_refused() {
        let cm = transformed(&smpl_source(2, 8), Mat3::identity(), 100.0);
        // (unit given, refused?)
        let cases = [
            (Some(1.0), true),
            (Some(0.0001), true),
            (Some(0.01), false),
            (None, false),
        ];
        for (unit_m, refused) in cases {
            let opts = RetargetOptions {
                unit_m,
                ..Default::default()
            };
            match retarget(&cm, &identity_map(), &opts) {
                Err(DataError::Invalid { path, msg }) => {
                    assert!(refused, "{unit_m:?}: {msg}");
                    assert_eq!(path, Path::new("smpl.bvh"));
                    for part in [
                        "height",
                        "m (head to lowest foot point",
                        "given",
                        "0.5–2.5 m",
                    ] {
                        assert!(msg.contains(part), "{unit_m:?}: {msg}");
                    }
                }
                Ok((_, rep)) => {
                    assert!(!refused, "{unit_m:?}: height {} m", rep.source_height_m);
                    assert!((1.3..=2.1).contains(&rep.source_height_m));
                }
                Err(e) => panic!("{unit_m:?}: {e}"),
            }
        }
    }

    /// `"rest": "auto"` on a rig whose zero pose lies down (the SMPL skeleton turned 90° about
    /// +Z in the file, joint frames as SMPL's): the motion is still upright and the limbs are
    /// SMPL's own; the stored path reproduces it exactly.
    #[test]
    fn auto_rest_recovers_a_rig_whose_zero_pose_lies_down() {
        let mut src = smpl_source(60, 9);
        // Mild, walking-like local rotations: the knees and elbows flex one way.
        for (t, f) in src.local.iter_mut().enumerate() {
            let ph = t as f64 * 0.2;
            for r in f.iter_mut() {
                *r = Mat3::identity();
            }
            f[0] = axis_angle_to_matrix(Vec3::y() * (0.3 * ph.sin()));
            f[4] = axis_angle_to_matrix(Vec3::x() * (0.8 + 0.4 * ph.sin()));
            f[5] = axis_angle_to_matrix(Vec3::x() * (0.8 + 0.4 * ph.cos()));
            f[18] = axis_angle_to_matrix(-Vec3::y() * (0.9 + 0.3 * ph.sin()));
            f[19] = axis_angle_to_matrix(Vec3::y() * (0.9 + 0.3 * ph.cos()));
            f[1] = axis_angle_to_matrix(Vec3::new(0.3 * ph.cos(), 0.0, 0.05));
            f[16] = axis_angle_to_matrix(Vec3::new(0.1, 0.2 * ph.sin(), 0.2));
        }
        // The file's zero pose: every offset turned 90° about +Z (lying), and the root
        // rotation turned back, so the posed body is the same.
        let lie = axis_angle_to_matrix(Vec3::z() * std::f64::consts::FRAC_PI_2);
        let mut lying = src.clone();
        for o in &mut lying.skeleton.offsets[1..] {
            *o = lie * *o;
        }
        for f in &mut lying.local {
            f[0] *= lie.transpose();
            for r in f[1..].iter_mut() {
                *r = lie * *r * lie.transpose();
            }
        }
        let mut map = identity_map();
        map.unit_m = Some(1.0);
        map.up = Some(UpAxis::Y);
        // The pose rule refuses it (lying: not above the feet, or not a person's height).
        assert!(retarget(&lying, &map, &RetargetOptions::default()).is_err());
        map.rest = RestRule::Auto;
        let (m, rep) = retarget(&lying, &map, &RetargetOptions::default()).unwrap();
        assert!(
            rep.alignment.contains("estimated from the motion"),
            "{}",
            rep.alignment
        );
        let (want, _) = retarget(&src, &identity_map(), &RetargetOptions::default()).unwrap();
        let local = m.local();
        let want_local = want.local();
        for t in 0..m.frames() {
            for j in [4, 5, 18, 19] {
                let e = geodesic_angle(&local[t][j], &want_local[t][j]);
                assert!(e < 1e-6, "frame {t} joint {j}: {e} rad");
            }
        }
        // Stored values taken from that estimate give the same motion.
        let c = rep.up.to_smpl();
        let g0 = lying.global(0);
        for j in 0..NUM_JOINTS {
            let a = (c * g0[j] * c.transpose()).transpose() * m.global[0][j];
            map.rest_alignment_deg[j] =
                Some(aagc_body::rotation::matrix_to_axis_angle(&a).map(f64::to_degrees));
        }
        let (stored, rep) = retarget(&lying, &map, &RetargetOptions::default()).unwrap();
        assert!(rep.alignment.contains("stored"), "{}", rep.alignment);
        for t in 0..m.frames() {
            for j in 0..NUM_JOINTS {
                assert!((stored.global[t][j] - m.global[t][j]).amax() < 1e-9);
            }
        }
    }

    #[test]
    fn null_joints_copy_the_parent_and_reference_frames_are_dropped() {
        let src = smpl_source(5, 5);
        let mut map = identity_map();
        map.map[22] = None;
        map.map[9] = None; // Spine3: looked through for Spine2's alignment.
        map.reference_frames = 2;
        let (m, rep) = retarget(&src, &map, &RetargetOptions::default()).unwrap();
        assert_eq!(rep.reference_frames_dropped, 2);
        assert_eq!(m.frames(), 3);
        for t in 0..3 {
            let g = src.global(t + 2);
            assert!((m.global[t][22] - m.global[t][20]).amax() < ROT_TOL);
            assert!((m.global[t][9] - m.global[t][6]).amax() < ROT_TOL);
            // Spine2 is aligned on Spine2 → {Neck, collars} and stays exact (same skeleton).
            assert!((m.global[t][6] - g[6]).amax() < ROT_TOL);
            assert!((m.pelvis[t] - src.root_pos[t + 2]).amax() < POS_TOL_M);
        }
    }

    #[test]
    fn momask_bvh_keeps_its_local_rotations() {
        let Some(dir) = crate::test_data::shared_data() else {
            return;
        };
        let src = crate::formats::bvh::read_bvh(
            &dir.join("smpl_motion/momask_template_aistpp_gBR_smpl_skeleton.bvh"),
        )
        .unwrap();
        let maps = crate::pipeline::jointmap::builtin();
        let map = maps.iter().find(|m| m.name == "momask_smpl_bvh").unwrap();
        let (m, rep) = retarget(&src, map, &RetargetOptions::default()).unwrap();
        assert_eq!(
            (rep.up, rep.unit_m, rep.unit_source),
            (UpAxis::Y, 1.0, UnitSource::Map)
        );
        let idx: Vec<Option<usize>> = map
            .map
            .iter()
            .map(|n| n.as_deref().and_then(|n| src.skeleton.index(n)))
            .collect();
        let local = m.local();
        let pos = m.joint_positions();
        let (mut worst_rot, mut worst_pos): (f64, f64) = (0.0, 0.0);
        for t in 0..src.frames() {
            let p_src = src.positions(t);
            for j in 0..NUM_JOINTS {
                match idx[j] {
                    Some(k) => {
                        worst_rot = worst_rot.max(geodesic_angle(&local[t][j], &src.local[t][k]));
                        worst_pos = worst_pos.max((pos[t][j] - p_src[k]).amax());
                    }
                    None => {
                        worst_rot = worst_rot.max(geodesic_angle(&local[t][j], &Mat3::identity()))
                    }
                }
            }
        }
        println!(
            "momask: max local-rotation difference {worst_rot:.3e} rad, max position difference {worst_pos:.3e} m"
        );
        assert!(worst_rot < MOMASK_ROT_TOL_RAD, "{worst_rot} rad");
        assert!(worst_pos < MOMASK_POS_TOL_M, "{worst_pos} m");
    }

    /// Every shared BVH retargets under its detected convention: plausible height, upright,
    /// and each single-child limb segment points where the source segment points.
    #[test]
    fn shared_bvh_retarget_plausibly() {
        let Some(dir) = crate::test_data::shared_data() else {
            return;
        };
        let maps = crate::pipeline::jointmap::builtin();
        // (file, expected frames after reference frames).
        let files = [
            ("mocap/cmu/131_01.bvh", 994),
            ("mocap/cmu/01_01.bvh", 2751),
            ("mocap/cmu/jumping_jacks_cmu.bvh", 125),
            ("mocap/fair/jumping.bvh", 654),
            ("mocap/fair/dab.bvh", 339),
        ];
        // SMPL joint → single SMPL child: hips, knees, shoulders, elbows.
        let limbs = [
            (1, 4),
            (2, 5),
            (4, 7),
            (5, 8),
            (16, 18),
            (17, 19),
            (18, 20),
            (19, 21),
        ];
        for (rel, frames) in files {
            let src = crate::formats::bvh::read_bvh(&dir.join(rel)).unwrap();
            let map = crate::pipeline::jointmap::detect(&src.skeleton, &maps).unwrap();
            let (m, rep) = retarget(&src, map, &RetargetOptions::default()).unwrap();
            println!(
                "{rel}: map {}, up {:?}, unit {:.5} m ({:?}), height {:.3} m, {} frames",
                map.name,
                rep.up,
                rep.unit_m,
                rep.unit_source,
                rep.source_height_m,
                m.frames()
            );
            assert_eq!(m.frames(), frames, "{rel}");
            assert!(m.validate().is_ok(), "{rel}");
            assert!(
                (PLAUSIBLE_HEIGHT_M.0..=PLAUSIBLE_HEIGHT_M.1).contains(&rep.source_height_m),
                "{rel}"
            );
            let idx: Vec<Option<usize>> = map
                .map
                .iter()
                .map(|n| n.as_deref().and_then(|n| src.skeleton.index(n)))
                .collect();
            let pos = m.joint_positions();
            let c = rep.up.to_smpl();
            let mut worst: f64 = 0.0;
            for t in (0..m.frames()).step_by(7) {
                let p = &pos[t];
                // Upright in the first frame: head above pelvis above the ankles.
                if t == 0 {
                    assert!(p[15].y > p[0].y && p[0].y > p[7].y.max(p[8].y), "{rel}");
                }
                let ps = src.positions(t + rep.reference_frames_dropped);
                for (j, k) in limbs {
                    let d_smpl = p[k] - p[j];
                    let d_src = c * (ps[idx[k].unwrap()] - ps[idx[j].unwrap()]);
                    // atan2 form: `Vector::angle` (acos) resolves only ~1.5e-8 rad near 0.
                    let ang = d_smpl.cross(&d_src).norm().atan2(d_smpl.dot(&d_src));
                    worst = worst.max(ang);
                }
                for r in &m.global[t] {
                    assert!(is_rotation(r, ROT_TOL));
                }
            }
            assert!(
                worst < LIMB_DIR_TOL_RAD,
                "{rel}: limb direction off by {worst} rad"
            );
            println!("  max limb direction difference {worst:.2e} rad");
            if map.name == "fair_animateddrawings" {
                // SOURCES.md: "about 0.039 m/unit, inferred from limb lengths".
                assert_eq!(rep.unit_source, UnitSource::Detected);
                assert!(
                    (rep.unit_m - 0.039).abs() < 0.2 * 0.039,
                    "{rel}: {}",
                    rep.unit_m
                );
            }
        }
    }
}
