//! Joint maps from source skeleton namings to the 24 SMPL joints.
//!
//! A [`JointMap`] names, for each SMPL joint, the source joint whose **global** frame drives the
//! same body segment (see `../shared/data/joint_maps.json`, "semantics"), plus what the naming
//! convention fixes about the file: its up axis, its length unit and how many leading frames are
//! a reference pose.
//!
//! # Decisions
//! - [`builtin`] holds the five conventions of `joint_maps.json` as Rust code (a test checks them
//!   against the file). Up axis: `fair_animateddrawings` is Z-up, the others Y-up. Unit: the
//!   three CMU conventions use the CMU unit 0.056444 m ((1/0.45) inch), `momask_smpl_bvh` metres,
//!   `fair_animateddrawings` none (the retargeter detects it). `cmu_bvh_motionbuilder` has one
//!   reference frame (cgspeed's T-pose frame 0), the others none.
//! - `cmu_bvh_motionbuilder` takes the spine entries of the file's "ASF-equivalent" alternative
//!   (`Spine2 → Spine1`, `Spine3 → Neck`) instead of its primary map (`Spine2 → Spine`,
//!   `Spine3 → Spine1`): the cgspeed BVH joints are the ASF bones renamed (`Spine` = upperback,
//!   `Spine1` = thorax, `Neck` = lowerneck, `Neck1` = upperneck; positions agree to 5e-6 m,
//!   test `cross_cmu_asf_bvh`), so only this choice drives each SMPL spine joint by the same
//!   body segment as the `cmu_asf_amc` map does; the primary map puts SMPL Spine2 on the
//!   upperback and differs from the ASF/AMC result of the same take by up to 38°.
//! - [`from_json_file`] accepts one map object or a whole file shaped like `joint_maps.json`.
//!   SMPL joints absent from `"map"` are unmapped (`null`); `"Pelvis"` must be mapped (it places
//!   the body). Fields other than the ones documented there (`files`, `notes`, `alternatives`, …)
//!   are ignored. Malformed fields are [`DataError::Key`] naming the field as a dotted path
//!   (`map.L_Knee`, `conventions.fair.up`); JSON syntax errors are [`DataError::Parse`].
//! - [`detect`]: a map fits a skeleton when it maps the pelvis and every source name it uses
//!   exists in the skeleton (exact, case-sensitive match); among fitting maps the one using the
//!   most distinct source joints wins, ties going to the earlier candidate.

use crate::{DataError, Result, SourceSkeleton, UpAxis};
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
}

impl JointMap {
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
        name: name.to_string(),
        map: rows.map(|r| r.map(str::to_string)),
        up: Some(up),
        unit_m,
        reference_frames,
    }
}

/// The built-in conventions, in this order: `cmu_bvh_motionbuilder`, `cmu_bvh_3dsmax`,
/// `cmu_asf_amc`, `fair_animateddrawings`, `momask_smpl_bvh` (maps as in
/// `../shared/data/joint_maps.json`; up axes, units and reference frames as in the module doc).
pub fn builtin() -> Vec<JointMap> {
    // Columns follow JOINT_NAMES: Pelvis, L_Hip, R_Hip, Spine1, L_Knee, R_Knee, Spine2, L_Ankle,
    // R_Ankle, Spine3, L_Foot, R_Foot, Neck, L_Collar, R_Collar, Head, L_Shoulder, R_Shoulder,
    // L_Elbow, R_Elbow, L_Wrist, R_Wrist, L_Hand, R_Hand.
    vec![
        table(
            "cmu_bvh_motionbuilder",
            [
                Some("Hips"),
                Some("LeftUpLeg"),
                Some("RightUpLeg"),
                Some("Spine"),
                Some("LeftLeg"),
                Some("RightLeg"),
                Some("Spine1"),
                Some("LeftFoot"),
                Some("RightFoot"),
                Some("Neck"),
                Some("LeftToeBase"),
                Some("RightToeBase"),
                Some("Neck1"),
                Some("LeftShoulder"),
                Some("RightShoulder"),
                Some("Head"),
                Some("LeftArm"),
                Some("RightArm"),
                Some("LeftForeArm"),
                Some("RightForeArm"),
                Some("LeftHand"),
                Some("RightHand"),
                Some("LeftFingerBase"),
                Some("RightFingerBase"),
            ],
            UpAxis::Y,
            Some(CMU_UNIT_M),
            1,
        ),
        table(
            "cmu_bvh_3dsmax",
            [
                Some("Hips"),
                Some("LeftHip"),
                Some("RightHip"),
                Some("Chest"),
                Some("LeftKnee"),
                Some("RightKnee"),
                Some("Chest"),
                Some("LeftAnkle"),
                Some("RightAnkle"),
                Some("Chest2"),
                Some("LeftToe"),
                Some("RightToe"),
                Some("Neck"),
                Some("LeftCollar"),
                Some("RightCollar"),
                Some("Head"),
                Some("LeftShoulder"),
                Some("RightShoulder"),
                Some("LeftElbow"),
                Some("RightElbow"),
                Some("LeftWrist"),
                Some("RightWrist"),
                Some("lhand"),
                Some("rhand"),
            ],
            UpAxis::Y,
            Some(CMU_UNIT_M),
            0,
        ),
        table(
            "cmu_asf_amc",
            [
                Some("root"),
                Some("lfemur"),
                Some("rfemur"),
                Some("upperback"),
                Some("ltibia"),
                Some("rtibia"),
                Some("thorax"),
                Some("lfoot"),
                Some("rfoot"),
                Some("lowerneck"),
                Some("ltoes"),
                Some("rtoes"),
                Some("upperneck"),
                Some("lclavicle"),
                Some("rclavicle"),
                Some("head"),
                Some("lhumerus"),
                Some("rhumerus"),
                Some("lradius"),
                Some("rradius"),
                Some("lwrist"),
                Some("rwrist"),
                Some("lhand"),
                Some("rhand"),
            ],
            UpAxis::Y,
            Some(CMU_UNIT_M),
            0,
        ),
        table(
            "fair_animateddrawings",
            [
                Some("Hips"),
                Some("LeftUpLeg"),
                Some("RightUpLeg"),
                Some("Spine1"),
                Some("LeftLeg"),
                Some("RightLeg"),
                Some("Spine2"),
                Some("LeftFoot"),
                Some("RightFoot"),
                Some("Spine3"),
                Some("LeftToeBase"),
                Some("RightToeBase"),
                Some("Neck"),
                Some("LeftShoulder"),
                Some("RightShoulder"),
                Some("Head"),
                Some("LeftArm"),
                Some("RightArm"),
                Some("LeftForeArm"),
                Some("RightForeArm"),
                Some("LeftHand"),
                Some("RightHand"),
                Some("LeftHandEnd"),
                Some("RightHandEnd"),
            ],
            UpAxis::Z,
            None,
            0,
        ),
        table(
            "momask_smpl_bvh",
            [
                Some("Hips"),
                Some("LeftUpLeg"),
                Some("RightUpLeg"),
                Some("Spine"),
                Some("LeftLeg"),
                Some("RightLeg"),
                Some("Spine1"),
                Some("LeftFoot"),
                Some("RightFoot"),
                Some("Spine2"),
                Some("LeftToe"),
                Some("RightToe"),
                Some("Neck"),
                Some("LeftShoulder"),
                Some("RightShoulder"),
                Some("Head"),
                Some("LeftArm"),
                Some("RightArm"),
                Some("LeftForeArm"),
                Some("RightForeArm"),
                Some("LeftHand"),
                Some("RightHand"),
                None,
                None,
            ],
            UpAxis::Y,
            Some(1.0),
            0,
        ),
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
    Ok(JointMap {
        name,
        map,
        up,
        unit_m,
        reference_frames,
    })
}

/// Parses joint maps from JSON text; `path` names the file in messages and gives the default
/// name (its stem) of a single map without `"name"`.
///
/// Accepted shapes: one map object `{"name"?: str, "map": {SMPL joint: source joint | null},
/// "up"?: "y" | "z", "unit_m"?: number, "reference_frames"?: int}`, or a file shaped like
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
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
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
        JointMap {
            name: name.to_string(),
            map,
            up: None,
            unit_m: None,
            reference_frames: 0,
        }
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
        let mut builtin_names: Vec<&str> = builtin.iter().map(|m| m.name.as_str()).collect();
        builtin_names.sort();
        let mut file_names: Vec<&str> = conv.keys().map(String::as_str).collect();
        file_names.sort();
        assert_eq!(builtin_names, file_names);
        for m in &builtin {
            let c = &conv[&m.name];
            // The MotionBuilder map takes the "ASF-equivalent" alternative's entries (module doc).
            let alt = (m.name == "cmu_bvh_motionbuilder").then(|| {
                let alts = c["alternatives"].as_object().unwrap();
                alts.iter()
                    .find(|(k, _)| k.starts_with("ASF-equivalent"))
                    .unwrap()
                    .1
                    .clone()
            });
            for (j, smpl) in JOINT_NAMES.iter().enumerate() {
                let want = match alt.as_ref().and_then(|a| a.get(*smpl)) {
                    Some(v) => v.as_str(),
                    None => c["map"][*smpl].as_str(),
                };
                assert!(c["map"].get(*smpl).is_some(), "{}: {smpl} absent", m.name);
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
        }
        // The file itself loads as the same maps (its extra fields are ignored).
        let loaded = from_json_file(&path).unwrap();
        assert_eq!(loaded.len(), builtin.len());
        for a in &loaded {
            let b = builtin.iter().find(|b| b.name == a.name).unwrap();
            if a.name == "cmu_bvh_motionbuilder" {
                let differ: Vec<&str> = (0..NUM_JOINTS)
                    .filter(|&j| a.map[j] != b.map[j])
                    .map(|j| JOINT_NAMES[j])
                    .collect();
                assert_eq!(differ, ["Spine2", "Spine3"]);
            } else {
                assert_eq!(a.map, b.map);
            }
            assert_eq!((a.up, a.unit_m, a.reference_frames), (None, None, 0));
        }
        let mb = &builtin[0];
        assert_eq!(mb.reference_frames, 1);
        assert!(builtin[1..].iter().all(|m| m.reference_frames == 0));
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
                let src = crate::bvh::read_bvh(&dir.join(f)).unwrap();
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
        let src = crate::bvh::read_bvh(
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
