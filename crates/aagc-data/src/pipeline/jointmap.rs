//! Joint maps from source skeleton namings to the 24 SMPL joints.
//!
//! A [`JointMap`] names, for each SMPL joint, the source joint whose **global** frame drives the
//! same body segment (see `../shared/data/joint_maps.json`, "semantics"), plus what the naming
//! convention fixes about the file: its up axis, its length unit, how many leading frames are
//! a reference pose, how the rest alignment is found ([`RestRule`]; stored alignments for rigs
//! without a standing zero pose) and constant per-joint alignment offsets of the convention.
//!
//! # Decisions
//! - [`builtin`] holds the five conventions of `joint_maps.json` as Rust code (a test checks them
//!   against the file, with the spine entries below), then five corpus namings
//!   (`../shared/data/corpus/SOURCES.md`), each detected from the joint names:
//!
//!   | name | files | up | unit (m) | reference frames | rest |
//!   |---|---|---|---|---|---|
//!   | `cmu_bvh_motionbuilder` | cgspeed CMU BVH, MotionBuilder-friendly | Y | 0.056444 (CMU) | 1 (T-pose) | pose |
//!   | `cmu_bvh_3dsmax` | cgspeed CMU BVH, 3dsMax-friendly | Y | CMU | 0 | pose |
//!   | `cmu_asf_amc` | CMU ASF/AMC | Y | CMU | 0 | pose |
//!   | `fair_animateddrawings` | Meta AnimatedDrawings | Z | detected | 0 | pose |
//!   | `momask_smpl_bvh` | MoMask SMPL-skeleton BVH | Y | 1 | 0 | pose |
//!   | `cgspeed_daz_poser` | cgspeed CMU BVH, DAZ/Poser-friendly (`hip abdomen chest neck head`, `lThigh lShin lFoot`, `lCollar lShldr lForeArm lHand`, fingers) | Y | 0.01 | 0 (the gate finds the reference and blend frames) | pose + 10 offsets |
//!   | `second_life_bvh` | the same body names without finger joints (Second Life / Poser BVH) | detected | detected | 0 | pose |
//!   | `cmu_asf_names_bvh` | CMU BVH with the ASF bone names (`hip lfemur ltibia … upperback thorax lowerneck`; corpus 16_01, 16_02) | Y | CMU | 0 | pose |
//!   | `reallusion_cc_base` | Reallusion Character Creator `CC_Base_*` rig (twist, share, rib and breast bones and `CC_Base_Pelvis` unused) | Y | 0.01 | 0 | auto, stored |
//!   | `bandai_namco` | Bandai-Namco Research rig (`Hips Spine Chest Neck Head`, `UpperLeg_L …`, under `joint_Root`; `_L` = the subject's left) | Y | 0.01 | 0 | auto, stored |
//!
//! - **Spine entries, anatomical in every naming.** SMPL `Spine3` (the upper chest) is driven by
//!   the thorax segment and SMPL `Neck` by the lower neck: ASF `thorax`/`lowerneck`, DAZ
//!   `chest`/`neck`, MotionBuilder BVH `Spine1`/`Neck`, 3dsMax BVH `Chest2`/`lowerneck`; SMPL
//!   `Spine2` by the thorax too (3dsMax `Chest2`, not `Chest` = upperback). The cgspeed BVH
//!   joints are the ASF bones renamed (MotionBuilder: `Spine` = upperback, `Spine1` = thorax,
//!   `Neck` = lowerneck, `Neck1` = upperneck, positions agree to 5e-6 m, test
//!   `cross_cmu_asf_bvh`; 3dsMax: `Chest`, `Chest2`, `lowerneck`, `Neck`), so every CMU naming
//!   drives each SMPL spine joint by the same body segment. The earlier choice (`Spine3 →`
//!   lowerneck, `Neck →` upperneck) put SMPL's upper chest on the neck: the DAZ figure has no
//!   such split, and its `chest`/`neck` import of a take differed from the ASF import by 16° at
//!   Spine3 and Neck whatever the alignment. This deviates from `joint_maps.json` in
//!   `cmu_bvh_motionbuilder` (`Spine2`, `Neck`), `cmu_bvh_3dsmax` (`Spine2`, `Neck`) and
//!   `cmu_asf_amc` (`Spine3`, `Neck`); `fair_animateddrawings` and `momask_smpl_bvh` are
//!   SMPL-like namings and already anatomical.
//! - **Alignment offsets** (`alignment_offsets_deg`): `cgspeed_daz_poser` carries the constant
//!   rotations between its import and the ASF/AMC import of the same takes (neck and head 16°
//!   from cgspeed's retarget; elbows, wrists 20–27° from the DAZ hand offset geometry; ankles
//!   ~20°), fitted on CMU subject 02's cross-convention pairs ([`DAZ_OFFSETS_DEG`]).
//!   `second_life_bvh` has none (no Second Life recording of a take with a reference import).
//! - **Stored rest alignments** (`rest_alignment_deg`): `reallusion_cc_base` and `bandai_namco`
//!   have no standing zero pose, so `"rest": "auto"` with the auto estimate pooled over clips
//!   stored per joint ([`CC_REST_DEG`], [`BANDAI_REST_DEG`]; generator:
//!   `examples/pool_rest_alignment.rs`).
//! - [`from_json_file`] accepts one map object or a whole file shaped like `joint_maps.json`.
//!   SMPL joints absent from `"map"` are unmapped (`null`); `"Pelvis"` must be mapped (it places
//!   the body). Fields other than the ones documented there (`files`, `notes`, `alternatives`, …)
//!   are ignored. Malformed fields are [`DataError::Key`] naming the field as a dotted path
//!   (`map.L_Knee`, `conventions.fair.up`); JSON syntax errors are [`DataError::Parse`].
//! - [`detect`]: a map fits a skeleton when it maps the pelvis and every source name it uses
//!   exists in the skeleton (exact, case-sensitive match); among fitting maps the one using the
//!   most distinct source joints wins, ties going to the earlier candidate.

use crate::{DataError, Result, SourceSkeleton, UpAxis};
use aagc_body::Vec3;
use aagc_body::skeleton::{JOINT_NAMES, NUM_JOINTS, joint_index};
use serde_json::Value;
use std::path::Path;

/// The CMU length unit in metres: 1 unit = (1/0.45) inch (mocap.cs.cmu.edu FAQ).
pub const CMU_UNIT_M: f64 = 0.0254 / 0.45;

/// A map from a source naming to SMPL joints: for each SMPL joint, the source joint whose
/// global frame drives the same body segment (`None`: no counterpart, local rotation identity).
#[derive(Clone, Debug, PartialEq)]
pub struct JointMap {
    /// Convention name, e.g. `cmu_bvh_motionbuilder`.
    pub name: String,
    /// Source joint per SMPL joint.
    pub map: [Option<String>; NUM_JOINTS],
    /// Up axis if the convention fixes it; else detected from the rest skeleton.
    pub up: Option<UpAxis>,
    /// Metres per source unit if the convention fixes it; else detected or given by `--unit`.
    pub unit_m: Option<f64>,
    /// Leading frames that are a reference pose, not motion (cgspeed MotionBuilder BVH: 1).
    pub reference_frames: usize,
    /// How the rest alignments `A[j]` are found (`"rest"` in JSON; retarget module doc, step 6).
    pub rest: RestRule,
    /// Stored rest alignments `A[j]` per SMPL joint (`"rest_alignment_deg"`): rotation vectors
    /// (axis × angle, degrees, SMPL axes) that replace the estimate of the joints they list.
    pub rest_alignment_deg: [Option<Vec3>; NUM_JOINTS],
    /// Per-convention constant offsets `Q[j]` (`"alignment_offsets_deg"`): rotation vectors
    /// (axis × angle, degrees) in the SMPL joint's own frame, `A[j] ← A[j] · Q[j]`.
    pub alignment_offsets_deg: [Option<Vec3>; NUM_JOINTS],
}

/// How a joint map's rest alignments `A[j]` are found (retarget module doc, step 6).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RestRule {
    /// From the zero-rotation pose of the source skeleton (`"rest": "pose"`, the default): it
    /// must be a standing T-pose-like pose.
    #[default]
    Pose,
    /// Estimated from the motion (`"rest": "auto"`), for rigs whose zero-rotation pose is not a
    /// standing pose (Character Creator: every bone along its parent's +Y; Bandai-Namco: the
    /// spine along +X); see `crate::pipeline::auto_rest`.
    Auto,
}

impl JointMap {
    /// A map with the given source joints and every other field at its default: up axis and
    /// unit detected, no reference frames, rest alignment from the zero-rotation pose, nothing
    /// stored, no offsets.
    pub fn new(name: &str, map: [Option<String>; NUM_JOINTS]) -> JointMap {
        JointMap {
            name: name.to_string(),
            map,
            up: None,
            unit_m: None,
            reference_frames: 0,
            rest: RestRule::Pose,
            rest_alignment_deg: [None; NUM_JOINTS],
            alignment_offsets_deg: [None; NUM_JOINTS],
        }
    }

    /// The distinct source joint names the map uses, in SMPL joint order.
    pub fn source_joints(&self) -> Vec<&str> {
        let mut out: Vec<&str> = Vec::new();
        for s in self.map.iter().flatten() {
            if !out.contains(&s.as_str()) {
                out.push(s);
            }
        }
        out
    }

    /// The source names the map uses that `skeleton` lacks (empty when all exist).
    pub fn missing_in<'a>(&'a self, skeleton: &SourceSkeleton) -> Vec<&'a str> {
        self.source_joints()
            .into_iter()
            .filter(|n| skeleton.index(n).is_none())
            .collect()
    }

    /// `true` when the map maps the pelvis and every source name it uses is in `skeleton`.
    pub fn fits(&self, skeleton: &SourceSkeleton) -> bool {
        self.map[0].is_some() && self.missing_in(skeleton).is_empty()
    }
}

/// One row per SMPL joint, in SMPL order (`JOINT_NAMES`).
fn table(
    name: &str,
    rows: [Option<&str>; NUM_JOINTS],
    up: UpAxis,
    unit_m: Option<f64>,
    reference_frames: usize,
) -> JointMap {
    JointMap {
        up: Some(up),
        unit_m,
        reference_frames,
        ..JointMap::new(name, rows.map(|r| r.map(str::to_string)))
    }
}

/// Per-joint rotation vectors (degrees) by SMPL joint name, for the built-in tables.
fn per_joint(values: &[(&str, [f64; 3])]) -> [Option<Vec3>; NUM_JOINTS] {
    let mut out = [None; NUM_JOINTS];
    for (name, v) in values {
        let j = joint_index(name).expect("an SMPL joint name");
        out[j] = Some(Vec3::new(v[0], v[1], v[2]));
    }
    out
}

/// The source joint per SMPL joint in `JOINT_NAMES` order; `""` = no counterpart (`None`).
fn rows(names: [&str; NUM_JOINTS]) -> [Option<&str>; NUM_JOINTS] {
    names.map(|n| (!n.is_empty()).then_some(n))
}

/// The CMU ASF bone names (`lfemur`, `thorax`, …) in SMPL joint order, under the root joint's
/// name, which differs between the ASF/AMC files (`root`) and BVH files that keep the ASF names
/// (`hip`).
fn cmu_asf_names(root: &str) -> [&str; NUM_JOINTS] {
    [
        root,
        "lfemur",
        "rfemur",
        "upperback",
        "ltibia",
        "rtibia",
        "thorax",
        "lfoot",
        "rfoot",
        "thorax",
        "ltoes",
        "rtoes",
        "lowerneck",
        "lclavicle",
        "rclavicle",
        "head",
        "lhumerus",
        "rhumerus",
        "lradius",
        "rradius",
        "lwrist",
        "rwrist",
        "lhand",
        "rhand",
    ]
}

/// The cgspeed DAZ/Poser-friendly naming without the hand joints (module doc).
const DAZ_BODY: [&str; NUM_JOINTS] = [
    "hip", "lThigh", "rThigh", "abdomen", "lShin", "rShin", "chest", "lFoot", "rFoot", "chest", "",
    "", "neck", "lCollar", "rCollar", "head", "lShldr", "rShldr", "lForeArm", "rForeArm", "lHand",
    "rHand", "", "",
];

/// `cgspeed_daz_poser` alignment offsets `Q[j]` (rotation vectors, degrees, SMPL joint frame):
/// the constant rotation from the DAZ import of a take to its ASF/AMC import (`G_daz · Q ≈
/// G_asf`), fitted on CMU subject 02's four cross-convention pairs (02_01–02_04, AMC frames ≥ 9;
/// generator: test `daz_alignment_offsets_are_the_subject_02_fit` in
/// `tests/tests/cross_cmu_asf_bvh.rs`). The same fit on subject 03 (a test subject, not used)
/// is within 1.2° of these except the right ankle (2.2°). Joints without an offset: the fit is
/// below 1° (pelvis, spine, collars), or differs by subject (thighs 7.5° for subject 02 and
/// 8–10° away for 03, knees 1.3° vs 8–11° away: the DAZ figure is one body, the ASF skeleton the
/// subject's), or is inconsistent (hands, 15–17°), or the joint is unmapped (feet: DAZ has no
/// toe joint, the SMPL foot keeps the ankle's rotation).
pub const DAZ_OFFSETS_DEG: [(&str, [f64; 3]); 10] = [
    ("Neck", [-16.10, 0.03, -0.15]),
    ("Head", [15.90, 0.15, -0.75]),
    ("L_Shoulder", [-0.10, 0.75, -4.77]),
    ("R_Shoulder", [-0.09, -1.12, 4.11]),
    ("L_Elbow", [-2.28, 16.96, -10.18]),
    ("R_Elbow", [-1.88, -17.24, 9.75]),
    ("L_Wrist", [-1.98, 22.38, -15.68]),
    ("R_Wrist", [-1.15, -22.37, 15.33]),
    ("L_Ankle", [-4.89, 2.92, -20.20]),
    ("R_Ankle", [-2.26, -2.11, 20.10]),
];

/// `reallusion_cc_base` stored rest alignments `A[j]` (rotation vectors, degrees, SMPL axes):
/// the auto alignment ([`crate::pipeline::auto_rest`]) pooled over the 19 clips of CMU subject
/// 05 in the corpus (`dragonforged_ccrig/All_BVH/subjects/005/005_02` … `005_20`; subject 06, a
/// test subject, not used), by `examples/pool_rest_alignment.rs`. Clip-to-pooled spread
/// (median): 0.0–0.2° for the limbs down to the elbows and knees, 2–8° for the ankles, feet,
/// wrists, hands, 4–11° for the torso, neck and head.
pub const CC_REST_DEG: [(&str, [f64; 3]); 24] = [
    ("Pelvis", [-22.88, -0.01, 0.26]),
    ("L_Hip", [-0.30, -0.47, 178.13]),
    ("R_Hip", [-0.44, 1.48, -177.86]),
    ("Spine1", [-29.87, 0.72, 0.26]),
    ("L_Knee", [0.28, 10.33, -177.92]),
    ("R_Knee", [0.16, -10.00, 177.89]),
    ("Spine2", [0.69, 1.72, 0.25]),
    ("L_Ankle", [25.83, 87.65, 140.03]),
    ("R_Ankle", [29.19, -92.56, -137.23]),
    ("Spine3", [11.24, 2.54, -0.16]),
    ("L_Foot", [16.57, 97.51, 133.21]),
    ("R_Foot", [21.54, -77.82, -148.40]),
    ("Neck", [0.91, 2.30, 1.04]),
    ("L_Collar", [9.58, -8.95, 84.64]),
    ("R_Collar", [13.86, 13.41, -86.08]),
    ("Head", [-28.72, 4.38, -2.53]),
    ("L_Shoulder", [-19.35, -27.96, 92.85]),
    ("R_Shoulder", [-20.66, 27.06, -92.67]),
    ("L_Elbow", [-23.30, -23.81, 88.34]),
    ("R_Elbow", [-22.93, 24.60, -88.75]),
    ("L_Wrist", [-16.63, -51.69, 88.68]),
    ("R_Wrist", [-10.19, 37.69, -98.68]),
    ("L_Hand", [-16.81, -50.49, 95.45]),
    ("R_Hand", [-11.07, 35.54, -105.22]),
];

/// `bandai_namco` stored rest alignments `A[j]` (rotation vectors, degrees, SMPL axes): the
/// auto alignment ([`crate::pipeline::auto_rest`]) pooled over the 174 clips of
/// Bandai-Namco-Research-Motiondataset-1 (all of it; dataset 2 not used), by
/// `examples/pool_rest_alignment.rs`. Clip-to-pooled spread (median): 0.2–0.4° for hips and
/// knees, 4–6° for the pelvis, spine, ankles and feet, 8–19° for the neck, head, collars and
/// arms (the clips' postures differ; the pooled value is the medoid's neighbourhood mean). The
/// hands are unmapped.
pub const BANDAI_REST_DEG: [(&str, [f64; 3]); 22] = [
    ("Pelvis", [-0.35, 0.33, -89.26]),
    ("L_Hip", [-0.51, -0.56, 87.39]),
    ("R_Hip", [129.70, 123.40, 1.53]),
    ("Spine1", [-73.73, -66.62, -72.05]),
    ("L_Knee", [-4.83, -5.04, 90.88]),
    ("R_Knee", [122.99, 125.45, 6.72]),
    ("Spine2", [-75.68, -66.32, -73.39]),
    ("L_Ankle", [53.09, 47.00, 75.76]),
    ("R_Ankle", [-86.64, -78.64, 50.55]),
    ("Spine3", [-75.68, -66.32, -73.39]),
    ("L_Foot", [68.14, 62.51, 67.00]),
    ("R_Foot", [-73.43, -63.83, 61.75]),
    ("Neck", [-71.52, -66.43, -72.76]),
    ("L_Collar", [-7.00, -0.47, 1.74]),
    ("R_Collar", [172.02, 9.97, -7.46]),
    ("Head", [-69.62, -64.89, -74.63]),
    ("L_Shoulder", [2.82, -5.88, -0.10]),
    ("R_Shoulder", [179.11, 1.24, 7.33]),
    ("L_Elbow", [-1.81, -0.15, -4.02]),
    ("R_Elbow", [172.39, -2.54, 2.06]),
    ("L_Wrist", [-7.41, 6.64, -23.06]),
    ("R_Wrist", [163.88, -24.54, -3.49]),
];

/// The names of the built-in conventions, in the order of [`builtin`].
pub const BUILTIN_NAMES: [&str; 10] = [
    "cmu_bvh_motionbuilder",
    "cmu_bvh_3dsmax",
    "cmu_asf_amc",
    "fair_animateddrawings",
    "momask_smpl_bvh",
    "cgspeed_daz_poser",
    "second_life_bvh",
    "cmu_asf_names_bvh",
    "reallusion_cc_base",
    "bandai_namco",
];

/// The built-in conventions, in the order of [`BUILTIN_NAMES`]: the five of
/// `../shared/data/joint_maps.json` (with the anatomical spine entries of the module doc), then
/// the corpus namings (cgspeed DAZ/Poser, Second Life, CMU ASF names in BVH, Character Creator,
/// Bandai-Namco). Up axes, units, reference frames, rest rules and offsets as in the module doc.
pub fn builtin() -> Vec<JointMap> {
    // Columns follow JOINT_NAMES: Pelvis, L_Hip, R_Hip, Spine1, L_Knee, R_Knee, Spine2, L_Ankle,
    // R_Ankle, Spine3, L_Foot, R_Foot, Neck, L_Collar, R_Collar, Head, L_Shoulder, R_Shoulder,
    // L_Elbow, R_Elbow, L_Wrist, R_Wrist, L_Hand, R_Hand.
    let mut daz = DAZ_BODY;
    (daz[22], daz[23]) = ("lMid1", "rMid1");
    vec![
        table(
            "cmu_bvh_motionbuilder",
            rows([
                "Hips",
                "LeftUpLeg",
                "RightUpLeg",
                "Spine",
                "LeftLeg",
                "RightLeg",
                "Spine1",
                "LeftFoot",
                "RightFoot",
                "Spine1",
                "LeftToeBase",
                "RightToeBase",
                "Neck",
                "LeftShoulder",
                "RightShoulder",
                "Head",
                "LeftArm",
                "RightArm",
                "LeftForeArm",
                "RightForeArm",
                "LeftHand",
                "RightHand",
                "LeftFingerBase",
                "RightFingerBase",
            ]),
            UpAxis::Y,
            Some(CMU_UNIT_M),
            1,
        ),
        table(
            "cmu_bvh_3dsmax",
            rows([
                "Hips",
                "LeftHip",
                "RightHip",
                "Chest",
                "LeftKnee",
                "RightKnee",
                "Chest2",
                "LeftAnkle",
                "RightAnkle",
                "Chest2",
                "LeftToe",
                "RightToe",
                "lowerneck",
                "LeftCollar",
                "RightCollar",
                "Head",
                "LeftShoulder",
                "RightShoulder",
                "LeftElbow",
                "RightElbow",
                "LeftWrist",
                "RightWrist",
                "lhand",
                "rhand",
            ]),
            UpAxis::Y,
            Some(CMU_UNIT_M),
            0,
        ),
        table(
            "cmu_asf_amc",
            rows(cmu_asf_names("root")),
            UpAxis::Y,
            Some(CMU_UNIT_M),
            0,
        ),
        table(
            "fair_animateddrawings",
            rows([
                "Hips",
                "LeftUpLeg",
                "RightUpLeg",
                "Spine1",
                "LeftLeg",
                "RightLeg",
                "Spine2",
                "LeftFoot",
                "RightFoot",
                "Spine3",
                "LeftToeBase",
                "RightToeBase",
                "Neck",
                "LeftShoulder",
                "RightShoulder",
                "Head",
                "LeftArm",
                "RightArm",
                "LeftForeArm",
                "RightForeArm",
                "LeftHand",
                "RightHand",
                "LeftHandEnd",
                "RightHandEnd",
            ]),
            UpAxis::Z,
            None,
            0,
        ),
        table(
            "momask_smpl_bvh",
            rows([
                "Hips",
                "LeftUpLeg",
                "RightUpLeg",
                "Spine",
                "LeftLeg",
                "RightLeg",
                "Spine1",
                "LeftFoot",
                "RightFoot",
                "Spine2",
                "LeftToe",
                "RightToe",
                "Neck",
                "LeftShoulder",
                "RightShoulder",
                "Head",
                "LeftArm",
                "RightArm",
                "LeftForeArm",
                "RightForeArm",
                "LeftHand",
                "RightHand",
                "",
                "",
            ]),
            UpAxis::Y,
            Some(1.0),
            0,
        ),
        JointMap {
            alignment_offsets_deg: per_joint(&DAZ_OFFSETS_DEG),
            ..table("cgspeed_daz_poser", rows(daz), UpAxis::Y, Some(0.01), 0)
        },
        JointMap {
            up: None,
            ..table("second_life_bvh", rows(DAZ_BODY), UpAxis::Y, None, 0)
        },
        table(
            "cmu_asf_names_bvh",
            rows(cmu_asf_names("hip")),
            UpAxis::Y,
            Some(CMU_UNIT_M),
            0,
        ),
        JointMap {
            rest: RestRule::Auto,
            rest_alignment_deg: per_joint(&CC_REST_DEG),
            ..table(
                "reallusion_cc_base",
                rows([
                    "CC_Base_Hip",
                    "CC_Base_L_Thigh",
                    "CC_Base_R_Thigh",
                    "CC_Base_Waist",
                    "CC_Base_L_Calf",
                    "CC_Base_R_Calf",
                    "CC_Base_Spine01",
                    "CC_Base_L_Foot",
                    "CC_Base_R_Foot",
                    "CC_Base_Spine02",
                    "CC_Base_L_ToeBase",
                    "CC_Base_R_ToeBase",
                    "CC_Base_NeckTwist01",
                    "CC_Base_L_Clavicle",
                    "CC_Base_R_Clavicle",
                    "CC_Base_Head",
                    "CC_Base_L_Upperarm",
                    "CC_Base_R_Upperarm",
                    "CC_Base_L_Forearm",
                    "CC_Base_R_Forearm",
                    "CC_Base_L_Hand",
                    "CC_Base_R_Hand",
                    "CC_Base_L_Mid1",
                    "CC_Base_R_Mid1",
                ]),
                UpAxis::Y,
                Some(0.01),
                0,
            )
        },
        JointMap {
            rest: RestRule::Auto,
            rest_alignment_deg: per_joint(&BANDAI_REST_DEG),
            ..table(
                "bandai_namco",
                rows([
                    "Hips",
                    "UpperLeg_L",
                    "UpperLeg_R",
                    "Spine",
                    "LowerLeg_L",
                    "LowerLeg_R",
                    "Chest",
                    "Foot_L",
                    "Foot_R",
                    "Chest",
                    "Toes_L",
                    "Toes_R",
                    "Neck",
                    "Shoulder_L",
                    "Shoulder_R",
                    "Head",
                    "UpperArm_L",
                    "UpperArm_R",
                    "LowerArm_L",
                    "LowerArm_R",
                    "Hand_L",
                    "Hand_R",
                    "",
                    "",
                ]),
                UpAxis::Y,
                Some(0.01),
                0,
            )
        },
    ]
}

fn key_err(path: &Path, key: &str, msg: impl Into<String>) -> DataError {
    DataError::Key {
        path: path.to_path_buf(),
        key: key.to_string(),
        msg: msg.into(),
    }
}

/// Parses one map object; `prefix` is the dotted path of the object (`""` or
/// `"conventions.<name>."`) and `default_name` its name if it has no `"name"`.
fn parse_map_object(path: &Path, prefix: &str, default_name: &str, v: &Value) -> Result<JointMap> {
    let obj = v.as_object().ok_or_else(|| {
        let key = prefix.trim_end_matches('.');
        key_err(
            path,
            if key.is_empty() { "<root>" } else { key },
            "expected a JSON object",
        )
    })?;
    let k = |field: &str| format!("{prefix}{field}");
    let name = match obj.get("name") {
        None => default_name.to_string(),
        Some(Value::String(s)) if !s.is_empty() => s.clone(),
        Some(_) => return Err(key_err(path, &k("name"), "expected a non-empty string")),
    };
    let map_obj = match obj.get("map") {
        None => return Err(key_err(path, &k("map"), "missing")),
        Some(Value::Object(m)) => m,
        Some(_) => {
            return Err(key_err(
                path,
                &k("map"),
                "expected an object {SMPL joint name: source joint name or null}",
            ));
        }
    };
    let mut map: [Option<String>; NUM_JOINTS] = Default::default();
    for (smpl, src) in map_obj {
        let key = k(&format!("map.{smpl}"));
        let Some(j) = joint_index(smpl) else {
            return Err(key_err(
                path,
                &key,
                format!(
                    "unknown SMPL joint `{smpl}` (expected one of {})",
                    JOINT_NAMES.join(", ")
                ),
            ));
        };
        map[j] = match src {
            Value::Null => None,
            Value::String(s) if !s.is_empty() => Some(s.clone()),
            _ => {
                return Err(key_err(
                    path,
                    &key,
                    "expected a source joint name (non-empty string) or null",
                ));
            }
        };
    }
    if map[0].is_none() {
        return Err(key_err(
            path,
            &k("map.Pelvis"),
            "the pelvis must be mapped (it places the body)",
        ));
    }
    let up = match obj.get("up") {
        None | Some(Value::Null) => None,
        Some(Value::String(s)) if s.eq_ignore_ascii_case("y") => Some(UpAxis::Y),
        Some(Value::String(s)) if s.eq_ignore_ascii_case("z") => Some(UpAxis::Z),
        Some(_) => return Err(key_err(path, &k("up"), "expected \"y\" or \"z\"")),
    };
    let unit_m = match obj.get("unit_m") {
        None | Some(Value::Null) => None,
        Some(v) => match v.as_f64() {
            Some(u) if u.is_finite() && u > 0.0 => Some(u),
            _ => {
                return Err(key_err(
                    path,
                    &k("unit_m"),
                    "expected a positive number (metres per source unit)",
                ));
            }
        },
    };
    let reference_frames = match obj.get("reference_frames") {
        None | Some(Value::Null) => 0,
        Some(v) => match v.as_u64() {
            Some(n) => usize::try_from(n)
                .map_err(|_| key_err(path, &k("reference_frames"), "too large"))?,
            None => {
                return Err(key_err(
                    path,
                    &k("reference_frames"),
                    "expected a non-negative integer",
                ));
            }
        },
    };
    let rest = match obj.get("rest") {
        None | Some(Value::Null) => RestRule::Pose,
        Some(Value::String(s)) if s.eq_ignore_ascii_case("pose") => RestRule::Pose,
        Some(Value::String(s)) if s.eq_ignore_ascii_case("auto") => RestRule::Auto,
        Some(_) => return Err(key_err(path, &k("rest"), "expected \"pose\" or \"auto\"")),
    };
    let rest_alignment_deg = parse_per_joint(path, &k("rest_alignment_deg"), obj)?;
    let alignment_offsets_deg = parse_per_joint(path, &k("alignment_offsets_deg"), obj)?;
    for (field, values) in [
        ("rest_alignment_deg", &rest_alignment_deg),
        ("alignment_offsets_deg", &alignment_offsets_deg),
    ] {
        if let Some(j) = (0..NUM_JOINTS).find(|&j| values[j].is_some() && map[j].is_none()) {
            return Err(key_err(
                path,
                &k(&format!("{field}.{}", JOINT_NAMES[j])),
                "the joint is not mapped (an unmapped joint keeps its parent's rotation)",
            ));
        }
    }
    Ok(JointMap {
        name,
        map,
        up,
        unit_m,
        reference_frames,
        rest,
        rest_alignment_deg,
        alignment_offsets_deg,
    })
}

/// An optional `{SMPL joint: [x, y, z]}` object of rotation vectors in degrees; `key` is its
/// dotted path (the last component is the field name in `obj`).
fn parse_per_joint(
    path: &Path,
    key: &str,
    obj: &serde_json::Map<String, Value>,
) -> Result<[Option<Vec3>; NUM_JOINTS]> {
    let field = key.rsplit('.').next().unwrap_or(key);
    let mut out = [None; NUM_JOINTS];
    let entries = match obj.get(field) {
        None | Some(Value::Null) => return Ok(out),
        Some(Value::Object(m)) => m,
        Some(_) => {
            return Err(key_err(
                path,
                key,
                "expected an object {SMPL joint name: [x, y, z] rotation vector in degrees}",
            ));
        }
    };
    for (smpl, v) in entries {
        let jkey = format!("{key}.{smpl}");
        let Some(j) = joint_index(smpl) else {
            return Err(key_err(
                path,
                &jkey,
                format!(
                    "unknown SMPL joint `{smpl}` (expected one of {})",
                    JOINT_NAMES.join(", ")
                ),
            ));
        };
        let xyz: Option<Vec<f64>> = v
            .as_array()
            .filter(|a| a.len() == 3)
            .and_then(|a| a.iter().map(Value::as_f64).collect());
        match xyz {
            Some(x) if x.iter().all(|c| c.is_finite()) => {
                out[j] = Some(Vec3::new(x[0], x[1], x[2]))
            }
            _ => {
                return Err(key_err(
                    path,
                    &jkey,
                    "expected three finite numbers [x, y, z] (rotation vector, degrees)",
                ));
            }
        }
    }
    Ok(out)
}

/// Parses joint maps from JSON text; `path` names the file in messages and gives the default
/// name (its stem) of a single map without `"name"`.
///
/// Accepted shapes: one map object `{"name"?: str, "map": {SMPL joint: source joint | null},
/// "up"?: "y" | "z", "unit_m"?: number, "reference_frames"?: int, "rest"?: "pose" | "auto",
/// "rest_alignment_deg"?: {SMPL joint: [x, y, z]}, "alignment_offsets_deg"?: {SMPL joint: [x,
/// y, z]}}` (the fields of [`JointMap`]), or a file shaped like
/// `joint_maps.json`, `{"conventions": {name: <map object>}}` (names from the keys; the maps come
/// in the order `serde_json` iterates the object, which is by name unless its `preserve_order`
/// feature is on).
pub fn from_json_str(path: &Path, text: &str) -> Result<Vec<JointMap>> {
    let v: Value = serde_json::from_str(text).map_err(|e| DataError::Parse {
        path: path.to_path_buf(),
        line: e.line(),
        msg: format!("invalid JSON: {e}"),
    })?;
    let Some(obj) = v.as_object() else {
        return Err(key_err(path, "<root>", "expected a JSON object"));
    };
    if let Some(conv) = obj.get("conventions") {
        let Some(conv) = conv.as_object() else {
            return Err(key_err(
                path,
                "conventions",
                "expected an object {name: map object}",
            ));
        };
        if conv.is_empty() {
            return Err(key_err(path, "conventions", "no conventions"));
        }
        return conv
            .iter()
            .map(|(name, m)| {
                let mut jm = parse_map_object(path, &format!("conventions.{name}."), name, m)?;
                jm.name = name.clone();
                Ok(jm)
            })
            .collect();
    }
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "custom".to_string());
    Ok(vec![parse_map_object(path, "", &stem, &v)?])
}

/// Reads joint maps from a JSON file (shapes as in [`from_json_str`]).
pub fn from_json_file(path: &Path) -> Result<Vec<JointMap>> {
    let bytes = crate::limits::read_file(path, crate::limits::MAX_INPUT_FILE_BYTES)?;
    let text = String::from_utf8(bytes)
        .map_err(|e| DataError::invalid(path, format!("not UTF-8 text: {e}")))?;
    from_json_str(path, &text)
}

/// The candidate that fits `skeleton` (maps the pelvis, every source name exists) using the most
/// distinct source joints; ties go to the earlier candidate. `None` when no candidate fits.
pub fn detect<'a>(skeleton: &SourceSkeleton, candidates: &'a [JointMap]) -> Option<&'a JointMap> {
    let mut best: Option<(&JointMap, usize)> = None;
    for m in candidates {
        if !m.fits(skeleton) {
            continue;
        }
        let n = m.source_joints().len();
        if best.is_none_or(|(_, b)| n > b) {
            best = Some((m, n));
        }
    }
    best.map(|(m, _)| m)
}

#[cfg(test)]
mod tests {
    use super::*;

    const UNIT_TOL: f64 = 1e-6;

    /// A map from `(SMPL joint name, source joint name)` pairs; other SMPL joints unmapped.
    fn from_pairs(name: &str, pairs: &[(&str, Option<&str>)]) -> JointMap {
        let mut map: [Option<String>; NUM_JOINTS] = Default::default();
        for (smpl, src) in pairs {
            map[joint_index(smpl).unwrap()] = src.map(str::to_string);
        }
        JointMap::new(name, map)
    }

    fn skeleton(names: &[&str]) -> SourceSkeleton {
        SourceSkeleton {
            names: names.iter().map(|s| s.to_string()).collect(),
            parents: (0..names.len())
                .map(|i| if i == 0 { None } else { Some(0) })
                .collect(),
            offsets: vec![aagc_body::Vec3::zeros(); names.len()],
            end_sites: vec![None; names.len()],
        }
    }

    /// Where the built-in maps deviate from `joint_maps.json` (the anatomical spine entries,
    /// module doc): (convention, SMPL joint, the file's primary entry, the built-in entry).
    const SPINE_DEVIATIONS: [(&str, &str, &str, &str); 6] = [
        ("cmu_bvh_motionbuilder", "Spine2", "Spine", "Spine1"),
        ("cmu_bvh_motionbuilder", "Neck", "Neck1", "Neck"),
        ("cmu_bvh_3dsmax", "Spine2", "Chest", "Chest2"),
        ("cmu_bvh_3dsmax", "Neck", "Neck", "lowerneck"),
        ("cmu_asf_amc", "Spine3", "lowerneck", "thorax"),
        ("cmu_asf_amc", "Neck", "upperneck", "lowerneck"),
    ];

    #[test]
    fn builtin_maps_equal_joint_maps_json() {
        let Some(dir) = crate::test_data::shared_data() else {
            return;
        };
        let path = dir.join("joint_maps.json");
        let text = std::fs::read_to_string(&path).unwrap();
        let json: Value = serde_json::from_str(&text).unwrap();
        let names: Vec<&str> = json["smpl_joint_names"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert_eq!(names, JOINT_NAMES);
        let conv = json["conventions"].as_object().unwrap();
        let builtin = builtin();
        let got: Vec<&str> = builtin.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(got, BUILTIN_NAMES);
        // The file's five conventions are the first five built-in maps.
        let mut file_names: Vec<&str> = conv.keys().map(String::as_str).collect();
        file_names.sort();
        let mut first: Vec<&str> = BUILTIN_NAMES[..5].to_vec();
        first.sort();
        assert_eq!(first, file_names);
        let deviation = |name: &str, smpl: &str| {
            SPINE_DEVIATIONS
                .iter()
                .find(|(n, j, _, _)| *n == name && *j == smpl)
        };
        for m in &builtin[..5] {
            let c = &conv[&m.name];
            for (j, smpl) in JOINT_NAMES.iter().enumerate() {
                assert!(c["map"].get(*smpl).is_some(), "{}: {smpl} absent", m.name);
                let file = c["map"][*smpl].as_str();
                let want = match deviation(&m.name, smpl) {
                    Some((_, _, was, now)) => {
                        assert_eq!(file, Some(*was), "{}: {smpl} in the file", m.name);
                        Some(*now)
                    }
                    None => file,
                };
                assert_eq!(m.map[j].as_deref(), want, "{}: {smpl}", m.name);
            }
            // Axes and units where the file states them in words.
            if let Some(axes) = c["axes"].as_str() {
                let want = if axes.starts_with("Z up") {
                    UpAxis::Z
                } else {
                    assert!(axes.starts_with("Y up"), "{axes}");
                    UpAxis::Y
                };
                assert_eq!(m.up, Some(want), "{}", m.name);
            }
            if let Some(units) = c["units"].as_str() {
                if units.contains("0.056444") {
                    assert!(
                        (m.unit_m.unwrap() - 0.056444).abs() < UNIT_TOL,
                        "{}",
                        m.name
                    );
                } else {
                    assert!(units.starts_with("unstated"), "{units}");
                    assert_eq!(m.unit_m, None, "{}", m.name);
                }
            }
            assert_eq!(m.rest, RestRule::Pose);
            assert_eq!(m.alignment_offsets_deg, [None; NUM_JOINTS], "{}", m.name);
        }
        // The file itself loads as the same maps but for the spine deviations (its extra fields
        // are ignored).
        let loaded = from_json_file(&path).unwrap();
        assert_eq!(loaded.len(), 5);
        for a in &loaded {
            let b = builtin.iter().find(|b| b.name == a.name).unwrap();
            let differ: Vec<&str> = (0..NUM_JOINTS)
                .filter(|&j| a.map[j] != b.map[j])
                .map(|j| JOINT_NAMES[j])
                .collect();
            let want: Vec<&str> = SPINE_DEVIATIONS
                .iter()
                .filter(|(n, ..)| *n == a.name)
                .map(|(_, j, ..)| *j)
                .collect();
            assert_eq!(differ, want, "{}", a.name);
            assert_eq!((a.up, a.unit_m, a.reference_frames), (None, None, 0));
        }
        let mb = &builtin[0];
        assert_eq!(mb.reference_frames, 1);
        assert!(builtin[1..].iter().all(|m| m.reference_frames == 0));
    }

    /// The corpus maps: every mapped joint of an auto map has a stored alignment, DAZ and
    /// Second Life share their body names, and each naming fits only its own map.
    #[test]
    fn corpus_maps_are_complete_and_tell_their_namings_apart() {
        let maps = builtin();
        let by_name = |n: &str| maps.iter().find(|m| m.name == n).unwrap();
        for name in ["reallusion_cc_base", "bandai_namco"] {
            let m = by_name(name);
            assert_eq!(m.rest, RestRule::Auto);
            for j in 0..NUM_JOINTS {
                assert_eq!(
                    m.map[j].is_some(),
                    m.rest_alignment_deg[j].is_some(),
                    "{name}: {}",
                    JOINT_NAMES[j]
                );
            }
        }
        let daz = by_name("cgspeed_daz_poser");
        let sl = by_name("second_life_bvh");
        let differ: Vec<&str> = (0..NUM_JOINTS)
            .filter(|&j| daz.map[j] != sl.map[j])
            .map(|j| JOINT_NAMES[j])
            .collect();
        assert_eq!(differ, ["L_Hand", "R_Hand"]);
        assert_eq!(
            daz.alignment_offsets_deg.iter().flatten().count(),
            DAZ_OFFSETS_DEG.len()
        );
        // Offsets and stored alignments only on mapped joints (as the JSON reader demands).
        for m in &maps {
            for j in 0..NUM_JOINTS {
                if m.map[j].is_none() {
                    assert!(
                        m.alignment_offsets_deg[j].is_none() && m.rest_alignment_deg[j].is_none(),
                        "{}: {}",
                        m.name,
                        JOINT_NAMES[j]
                    );
                }
            }
        }
        // A skeleton with exactly a map's source joints is detected as that map.
        for m in &maps {
            let names = m.source_joints();
            let got = detect(&skeleton(&names), &maps).map(|d| d.name.as_str());
            assert_eq!(got, Some(m.name.as_str()), "{names:?}");
        }
        // Second Life BVH (the DAZ body names, no fingers): its own map, not the DAZ one.
        let sl_names = [
            "hip", "abdomen", "chest", "neck", "head", "lCollar", "lShldr", "lForeArm", "lHand",
            "rCollar", "rShldr", "rForeArm", "rHand", "lThigh", "lShin", "lFoot", "rThigh",
            "rShin", "rFoot",
        ];
        let got = detect(&skeleton(&sl_names), &maps).map(|d| d.name.as_str());
        assert_eq!(got, Some("second_life_bvh"));
    }

    #[test]
    fn alignment_fields_parse_and_bad_ones_name_the_field() {
        let text = r#"{"name": "rig", "map": {"Pelvis": "Hips", "Neck": "neck"}, "rest": "auto",
            "rest_alignment_deg": {"Pelvis": [0, 90, 0]},
            "alignment_offsets_deg": {"Neck": [-16.1, 0.1, -0.5]}}"#;
        let m = &from_json_str(Path::new("m.json"), text).unwrap()[0];
        assert_eq!(m.rest, RestRule::Auto);
        assert_eq!(m.rest_alignment_deg[0], Some(Vec3::new(0.0, 90.0, 0.0)));
        assert_eq!(
            m.alignment_offsets_deg[12],
            Some(Vec3::new(-16.1, 0.1, -0.5))
        );
        assert_eq!(m.alignment_offsets_deg.iter().flatten().count(), 1);
        let cases = [
            (r#""rest": "tpose""#, "rest"),
            (r#""rest": 1"#, "rest"),
            (
                r#""alignment_offsets_deg": [1, 2, 3]"#,
                "alignment_offsets_deg",
            ),
            (
                r#""alignment_offsets_deg": {"Nek": [1, 2, 3]}"#,
                "alignment_offsets_deg.Nek",
            ),
            (
                r#""alignment_offsets_deg": {"Neck": [1, 2]}"#,
                "alignment_offsets_deg.Neck",
            ),
            (
                r#""rest_alignment_deg": {"Head": [1, "x", 3]}"#,
                "rest_alignment_deg.Head",
            ),
            (
                r#""alignment_offsets_deg": {"Head": [1, 2, 3]}"#,
                "alignment_offsets_deg.Head",
            ),
        ];
        for (field, want) in cases {
            let text = format!(r#"{{"map": {{"Pelvis": "Hips"}}, {field}}}"#);
            match from_json_str(Path::new("m.json"), &text) {
                Err(DataError::Key { key, .. }) => assert_eq!(key, want, "{field}"),
                other => panic!("{field}: expected a key error, got {other:?}"),
            }
        }
        // Inside a conventions file the path starts with the convention.
        let text = r#"{"conventions": {"a": {"map": {"Pelvis": "Hips"}, "rest": "x"}}}"#;
        match from_json_str(Path::new("m.json"), text) {
            Err(DataError::Key { key, .. }) => assert_eq!(key, "conventions.a.rest"),
            other => panic!("expected a key error, got {other:?}"),
        }
    }

    #[test]
    fn each_shared_bvh_is_detected_as_its_listed_convention() {
        let Some(dir) = crate::test_data::shared_data() else {
            return;
        };
        let json: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("joint_maps.json")).unwrap())
                .unwrap();
        let maps = builtin();
        let mut checked = 0;
        for (name, c) in json["conventions"].as_object().unwrap() {
            for f in c["files"].as_array().into_iter().flatten() {
                let f = f.as_str().unwrap();
                if !f.ends_with(".bvh") {
                    continue;
                }
                let src = crate::formats::bvh::read_bvh(&dir.join(f)).unwrap();
                let got = detect(&src.skeleton, &maps).map(|m| m.name.as_str());
                assert_eq!(got, Some(name.as_str()), "{f}");
                checked += 1;
            }
        }
        assert_eq!(checked, 9, "BVH files listed in joint_maps.json");
    }

    #[test]
    fn detect_prefers_the_map_using_most_joints_and_ties_go_first() {
        let skel = skeleton(&["Hips", "A", "B", "C"]);
        let small = from_pairs("small", &[("Pelvis", Some("Hips")), ("L_Hip", Some("A"))]);
        let big = from_pairs(
            "big",
            &[
                ("Pelvis", Some("Hips")),
                ("L_Hip", Some("A")),
                ("R_Hip", Some("B")),
            ],
        );
        let big2 = JointMap {
            name: "big2".into(),
            ..big.clone()
        };
        // Same source joint twice counts once.
        let dup = from_pairs(
            "dup",
            &[
                ("Pelvis", Some("Hips")),
                ("L_Hip", Some("A")),
                ("R_Hip", Some("A")),
                ("Spine1", Some("A")),
            ],
        );
        let misfit = from_pairs(
            "misfit",
            &[
                ("Pelvis", Some("Hips")),
                ("L_Hip", Some("A")),
                ("R_Hip", Some("B")),
                ("Spine1", Some("X")),
            ],
        );
        let no_pelvis = from_pairs("no_pelvis", &[("L_Hip", Some("A"))]);
        let cands = [small.clone(), misfit.clone(), big.clone(), big2, dup];
        assert_eq!(detect(&skel, &cands).unwrap().name, "big");
        assert_eq!(
            detect(&skel, std::slice::from_ref(&small)).unwrap().name,
            "small"
        );
        assert!(detect(&skel, &[misfit.clone(), no_pelvis]).is_none());
        assert_eq!(misfit.missing_in(&skel), ["X"]);
        assert!(detect(&skel, &[]).is_none());
    }

    #[test]
    fn a_single_map_from_a_json_file_works() {
        let Some(dir) = crate::test_data::shared_data() else {
            return;
        };
        let src = crate::formats::bvh::read_bvh(
            &dir.join("smpl_motion/momask_template_aistpp_gBR_smpl_skeleton.bvh"),
        )
        .unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("my_rig.json");
        let momask = &builtin()[4];
        let mut map = serde_json::Map::new();
        for (j, s) in momask.map.iter().enumerate() {
            map.insert(
                JOINT_NAMES[j].to_string(),
                s.as_ref().map_or(Value::Null, |s| Value::String(s.clone())),
            );
        }
        let obj = serde_json::json!({"map": map, "up": "y", "unit_m": 1.0, "reference_frames": 2, "note": "ignored"});
        std::fs::write(&path, serde_json::to_string_pretty(&obj).unwrap()).unwrap();
        let maps = from_json_file(&path).unwrap();
        assert_eq!(maps.len(), 1);
        let m = &maps[0];
        assert_eq!(m.name, "my_rig");
        assert_eq!(m.map, momask.map);
        assert_eq!(
            (m.up, m.unit_m, m.reference_frames),
            (Some(UpAxis::Y), Some(1.0), 2)
        );
        assert_eq!(detect(&src.skeleton, &maps).unwrap().name, "my_rig");
        // A named map with a partial "map" object: absent SMPL joints are unmapped.
        std::fs::write(&path, r#"{"name": "hips_only", "map": {"Pelvis": "Hips"}}"#).unwrap();
        let m = &from_json_file(&path).unwrap()[0];
        assert_eq!(m.name, "hips_only");
        assert_eq!(m.source_joints(), ["Hips"]);
        assert_eq!(m.up, None);
    }

    #[test]
    fn bad_json_maps_name_the_field() {
        let cases: [(&str, &str); 13] = [
            (r#"{"name": "x"}"#, "map"),
            (r#"{"map": ["Hips"]}"#, "map"),
            (
                r#"{"map": {"Pelvis": "Hips", "L_Kne": "LeftLeg"}}"#,
                "map.L_Kne",
            ),
            (r#"{"map": {"Pelvis": "Hips", "L_Knee": 3}}"#, "map.L_Knee"),
            (r#"{"map": {"Pelvis": "Hips", "L_Knee": ""}}"#, "map.L_Knee"),
            (r#"{"map": {"L_Knee": "LeftLeg"}}"#, "map.Pelvis"),
            (r#"{"map": {"Pelvis": "Hips"}, "up": "x"}"#, "up"),
            (r#"{"map": {"Pelvis": "Hips"}, "unit_m": "cm"}"#, "unit_m"),
            (r#"{"map": {"Pelvis": "Hips"}, "unit_m": -1}"#, "unit_m"),
            (
                r#"{"map": {"Pelvis": "Hips"}, "reference_frames": -1}"#,
                "reference_frames",
            ),
            (r#"{"map": {"Pelvis": "Hips"}, "name": 5}"#, "name"),
            (
                r#"{"conventions": {"a": {"map": {"Pelvis": "Hips"}}, "b": {"map": {"Hed": "H"}}}}"#,
                "conventions.b.map.Hed",
            ),
            (
                r#"{"conventions": {"a": {"files": []}}}"#,
                "conventions.a.map",
            ),
        ];
        for (text, want) in cases {
            match from_json_str(Path::new("m.json"), text) {
                Err(DataError::Key { path, key, msg }) => {
                    assert_eq!(key, want, "{text}: {msg}");
                    assert_eq!(path, Path::new("m.json"));
                }
                other => panic!("{text}: expected a key error, got {other:?}"),
            }
        }
        match from_json_str(Path::new("m.json"), "{\n\"map\": {\n\"Pelvis\": \n}") {
            Err(DataError::Parse { line, .. }) => assert_eq!(line, 4),
            other => panic!("expected a parse error, got {other:?}"),
        }
        assert!(matches!(
            from_json_file(Path::new("/nonexistent/m.json")),
            Err(DataError::Io { .. })
        ));
    }
}
