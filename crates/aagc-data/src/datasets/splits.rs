//! The built-in dataset splits of the paper (Sec. 4): which sequences fine-tune, validate and
//! test.
//!
//! | dataset | test | fine-tuning (train / validation) |
//! |---|---|---|
//! | DIP-IMU raw (`s_NN/*.pkl`) | subjects `s_09`, `s_10` (the DIP / TransPose test split) | `s_01`–`s_08`, split 70 / 30 per sequence |
//! | DIP network files | `imu_own_test.npz` | `imu_own_training.npz` / `imu_own_validation.npz` (DIP's own split, which the paper used) |
//! | TotalCapture (`sN_<motion>.pkl`) | subjects 4 and 5 | subjects 1–3, split 70 / 30 per sequence |
//! | AMASS, DIP synthetic, BVH, ASF/AMC, procedural | — | train |
//!
//! # Decisions
//! - **70 / 30 per sequence, by hash.** The paper splits "randomly … with a ratio of 70% to
//!   30%" without publishing the draw. A sequence goes to validation when the FNV-1a hash of
//!   `aagc-split-v1/<dataset>/<subject>/<sequence>` (lower case, mixed by the MurmurHash3
//!   finaliser) falls in the top 30 % of the 64-bit range ([`fine_tune_split`]). So a sequence's part never depends on which other files
//!   were given (training and validation prepared by separate commands cannot overlap); the
//!   ratio is 70 / 30 in expectation, not exactly, and not the paper's draw.
//! - DIP-IMU raw validation is our choice (the paper used DIP's provided split, i.e. the network
//!   files; prefer those to reproduce Table 1 for DIP-IMU).
//! - The subject is the parent folder (`s_01` … `s_10`) for DIP-IMU; for TotalCapture the file
//!   name prefix before the first `_` (`s1_acting1.pkl` → `s1`) or else a parent folder
//!   `S1` … `S5`. Files whose subject cannot be told have no split.
//!
//! # The real data of `../shared/data` ([`real_split`])
//! The motion capture beside the project (`../shared/data`: the 2.7 h corpus and the older
//! clips) is split **by subject or actor, never by file**, once, in the committed file
//! `crates/aagc-data/splits/real-v1.json` (embedded here): every file belongs to one group (a
//! CMU subject, an AIST++ dancer, an actor set), every group to one part, and the conversions
//! of one recording (DAZ BVH and ASF/AMC of a CMU take, the CC rig, duplicate copies) carry the
//! subject's group. Groups also carry the data's licence ([`RealGroup::licence`]), so that a
//! commercial-use model can leave out non-commercial data.
//!
//! | part | CMU subjects | AIST++ dancers | other |
//! |---|---|---|---|
//! | train | 01, 07, 10, 16, papagina martial arts | 20 (two of each genre) | procedural motion |
//! | validation | 02, 05, 14 | d03, d06, d09, d21, d30 | Meta AnimatedDrawings (dab, jumping, wave_hello) |
//! | test | 03, 06, 08, 11, 131 | d12, d15, d18, d24, d27 | Bandai-Namco (all) |
//!
//! - The Bandai-Namco files do not say which of the three actors performed them, so the whole
//!   set is one group; it is in the test part (the default model may not train on it, CC BY-NC).
//! - The validation and test parts each hold five of the ten AIST++ genres, one unseen dancer
//!   each; every genre is in training. The CMU test part holds every convention (ASF/AMC, DAZ
//!   BVH, the CC rig, the 3dsMax-friendly BVH); validation too.
//! - **The rule:** the test part is used only for the final table; model choice, early stopping
//!   and hyper-parameters use validation only. A file of `../shared/data` that no group names
//!   is an error of the split file (a test walks the data); files elsewhere are training data.

use crate::pipeline::sequence::Split;
use std::path::Path;
use std::sync::OnceLock;

/// DIP-IMU test subjects.
pub const DIP_IMU_TEST_SUBJECTS: [&str; 2] = ["s_09", "s_10"];
/// TotalCapture test subjects (the last two of five).
pub const TOTALCAPTURE_TEST_SUBJECTS: [&str; 2] = ["s4", "s5"];
/// TotalCapture fine-tuning subjects (the first three).
pub const TOTALCAPTURE_FINE_TUNE_SUBJECTS: [&str; 3] = ["s1", "s2", "s3"];
/// Share of the fine-tuning sequences that train (the rest validates).
pub const FINE_TUNE_TRAIN_FRACTION: f64 = 0.7;

/// FNV-1a 64 followed by the MurmurHash3 finaliser (FNV alone leaves the high bits of names
/// that differ only at the end nearly equal).
fn hash(s: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^= h >> 33;
    h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    h ^ (h >> 33)
}

/// Train or validation for a fine-tuning sequence `key` (see the module doc).
pub fn fine_tune_split(key: &str) -> Split {
    let h = hash(&format!("aagc-split-v1/{}", key.to_ascii_lowercase()));
    let u = (h >> 11) as f64 / (1u64 << 53) as f64;
    if u < FINE_TUNE_TRAIN_FRACTION {
        Split::Train
    } else {
        Split::Validation
    }
}

fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

/// The DIP-IMU subject of a raw file: its parent folder when named `s_NN`.
pub fn dip_imu_subject(path: &Path) -> Option<String> {
    let parent = path
        .parent()?
        .file_name()?
        .to_string_lossy()
        .to_ascii_lowercase();
    let digits = parent.strip_prefix("s_")?;
    (!digits.is_empty() && digits.chars().all(|c| c.is_ascii_digit())).then_some(parent)
}

/// The split of a DIP-IMU raw file.
pub fn dip_imu_split(path: &Path) -> Option<Split> {
    let subject = dip_imu_subject(path)?;
    Some(if DIP_IMU_TEST_SUBJECTS.contains(&subject.as_str()) {
        Split::Test
    } else {
        fine_tune_split(&format!("dip-imu/{subject}/{}", stem(path)))
    })
}

/// The TotalCapture subject (`s1` … `s5`) of a file.
pub fn totalcapture_subject(path: &Path) -> Option<String> {
    let ok = |s: &str| {
        let s = s.to_ascii_lowercase();
        let d = s.strip_prefix('s')?;
        (!d.is_empty() && d.chars().all(|c| c.is_ascii_digit()))
            .then_some(format!("s{}", d.trim_start_matches('0')))
    };
    let st = stem(path);
    st.split('_')
        .next()
        .and_then(ok)
        .or_else(|| ok(&path.parent()?.file_name()?.to_string_lossy()))
}

/// The split of a TotalCapture file.
pub fn totalcapture_split(path: &Path) -> Option<Split> {
    let subject = totalcapture_subject(path)?;
    if TOTALCAPTURE_TEST_SUBJECTS.contains(&subject.as_str()) {
        Some(Split::Test)
    } else if TOTALCAPTURE_FINE_TUNE_SUBJECTS.contains(&subject.as_str()) {
        Some(fine_tune_split(&format!(
            "totalcapture/{subject}/{}",
            stem(path)
        )))
    } else {
        None
    }
}

/// The split of a DIP network file, by its name (`imu_own_training` / `_validation` /
/// `_test`; any other name, e.g. DIP's synthetic sets: train).
pub fn dip_nn_split(path: &Path) -> Split {
    let s = stem(path);
    if s.contains("test") {
        Split::Test
    } else if s.contains("valid") {
        Split::Validation
    } else {
        Split::Train
    }
}

/// The committed split of the real data (`crates/aagc-data/splits/real-v1.json`).
pub const REAL_SPLIT_JSON: &str = include_str!("../../splits/real-v1.json");

/// A licence of the real data.
#[derive(Clone, Debug, PartialEq, Eq, serde::Deserialize)]
pub struct Licence {
    /// Its name and terms, in short.
    pub name: String,
    /// Whether a model trained on it may be used commercially.
    pub commercial: bool,
}

/// One group of the real split: a subject, a dancer or an actor set.
#[derive(Clone, Debug, PartialEq, Eq, serde::Deserialize)]
pub struct RealGroup {
    /// E.g. `cmu:02`, `aist:d04`, `bandai:actors`.
    pub id: String,
    /// The part it is in.
    pub part: Split,
    /// The key of its licence in [`RealSplit::licences`].
    pub licence: String,
    /// Path patterns: matched against the trailing components of a file's path, `*` within one
    /// component.
    pub paths: Vec<String>,
}

/// The parsed split file.
#[derive(Clone, Debug, PartialEq, Eq, serde::Deserialize)]
pub struct RealSplit {
    /// `real-v1`.
    pub version: String,
    /// The rule, in words.
    pub rule: String,
    /// Licence key → licence.
    pub licences: std::collections::BTreeMap<String, Licence>,
    /// Every group.
    pub groups: Vec<RealGroup>,
}

/// The committed real split (parsed once; the file is checked by this module's tests).
pub fn real_split() -> &'static RealSplit {
    static SPLIT: OnceLock<RealSplit> = OnceLock::new();
    SPLIT.get_or_init(|| {
        serde_json::from_str(REAL_SPLIT_JSON).expect("splits/real-v1.json parses (tested)")
    })
}

/// `*` matches any run of characters (also none) inside one path component.
fn component_matches(pattern: &str, s: &str) -> bool {
    match pattern.split_once('*') {
        None => pattern == s,
        Some((head, rest)) => {
            let Some(tail) = s.strip_prefix(head) else {
                return false;
            };
            (0..=tail.len())
                .filter(|&i| tail.is_char_boundary(i))
                .any(|i| component_matches(rest, &tail[i..]))
        }
    }
}

/// Whether `pattern` (components separated by `/`) matches the last components of `path`.
pub fn path_matches(pattern: &str, path: &Path) -> bool {
    let comps: Vec<String> = path
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let pat: Vec<&str> = pattern.split('/').collect();
    comps.len() >= pat.len()
        && pat
            .iter()
            .zip(&comps[comps.len() - pat.len()..])
            .all(|(p, c)| component_matches(p, c))
}

impl RealSplit {
    /// The group whose patterns match `path`, if any (the first; the tests check that no file of
    /// the shared data matches two).
    pub fn group_of(&self, path: &Path) -> Option<&RealGroup> {
        self.groups
            .iter()
            .find(|g| g.paths.iter().any(|p| path_matches(p, path)))
    }

    /// The licence of a group.
    pub fn licence_of(&self, g: &RealGroup) -> Option<&Licence> {
        self.licences.get(&g.licence)
    }
}

/// The split of a motion-capture or SMPL-parameter file: its [`real_split`] group's part, or
/// [`Split::Train`] for files the split does not name (the user's own data).
pub fn motion_split(path: &Path) -> Split {
    real_split().group_of(path).map_or(Split::Train, |g| g.part)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    #[test]
    fn real_split_file_is_consistent() {
        let s = real_split();
        assert_eq!(s.version, "real-v1");
        let mut ids = std::collections::HashSet::new();
        for g in &s.groups {
            assert!(ids.insert(g.id.as_str()), "group {} twice", g.id);
            assert!(s.licence_of(g).is_some(), "{}: licence {}", g.id, g.licence);
            assert!(!g.paths.is_empty(), "{}", g.id);
        }
        let bandai = s.groups.iter().find(|g| g.id == "bandai:actors").unwrap();
        assert!(!s.licence_of(bandai).unwrap().commercial);
        assert_eq!(bandai.part, Split::Test);
    }

    #[test]
    fn patterns_match_trailing_components() {
        let p = |s: &str| PathBuf::from(s);
        let cases = [
            (
                "corpus/aistpp/motions/*_d04_*",
                "/x/shared/data/corpus/aistpp/motions/gBR_sBM_cAll_d04_mBR0_ch01.pkl",
                true,
            ),
            (
                "corpus/aistpp/motions/*_d04_*",
                "/x/corpus/aistpp/motions/gBR_sBM_cAll_d14_mBR0_ch01.pkl",
                false,
            ),
            (
                "mocap/cmu/131_0*.bvh",
                "../shared/data/mocap/cmu/131_02.bvh",
                true,
            ),
            (
                "mocap/cmu/131_0*.bvh",
                "../shared/data/mocap/cmu/01_01.bvh",
                false,
            ),
            ("mocap/cmu/01_01.bvh", "mocap/cmu/01_01.bvh", true),
            ("mocap/cmu/01_01.bvh", "cmu/01_01.bvh", false),
            (
                "corpus/cmu/przestr_daz/data/02/*",
                "/d/corpus/cmu/przestr_daz/data/02/02_01.bvh.gz",
                true,
            ),
            (
                "corpus/cmu/przestr_daz/data/02/*",
                "/d/corpus/cmu/przestr_daz/data/03/03_01.bvh.gz",
                false,
            ),
            ("a/*b*c", "a/xbyc", true),
            ("a/*b*c", "a/xbyd", false),
        ];
        for (pat, path, want) in cases {
            assert_eq!(path_matches(pat, &p(path)), want, "{pat} ~ {path}");
        }
        assert_eq!(motion_split(&p("/home/me/my_walk.bvh")), Split::Train);
        assert_eq!(
            motion_split(&p("/d/shared/data/mocap/cmu/131_03.bvh")),
            Split::Test
        );
    }

    /// Every motion file of `../shared/data` is in exactly one group, so in exactly one part;
    /// every group of the file matches some file; the cross-convention pairs and duplicate
    /// takes that SOURCES.md names share a part.
    #[test]
    fn every_shared_file_is_in_one_part_by_subject() {
        let Some(data) = crate::test_data::shared_data() else {
            return;
        };
        let s = real_split();
        let mut files = Vec::new();
        let mut stack = vec![data.clone()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    files.push(p);
                }
            }
        }
        let motion_ext = [
            ".bvh", ".bvh.gz", ".amc", ".amc.gz", ".asf", ".asf.gz", ".pkl", ".npz",
        ];
        let not_motion = ["imu/transpose_example/"];
        let mut used = std::collections::HashSet::new();
        let mut per_part = std::collections::BTreeMap::<String, usize>::new();
        for f in &files {
            let rel = f
                .strip_prefix(&data)
                .unwrap()
                .to_string_lossy()
                .replace('\\', "/");
            if !motion_ext.iter().any(|e| rel.ends_with(e))
                || not_motion.iter().any(|n| rel.starts_with(n))
            {
                continue;
            }
            let hits: Vec<&str> = s
                .groups
                .iter()
                .filter(|g| g.paths.iter().any(|p| path_matches(p, f)))
                .map(|g| g.id.as_str())
                .collect();
            assert_eq!(hits.len(), 1, "{rel}: in groups {hits:?}");
            used.insert(hits[0]);
            let g = s.group_of(f).unwrap();
            *per_part.entry(format!("{}", g.part)).or_default() += 1;
        }
        for g in &s.groups {
            assert!(
                used.contains(g.id.as_str()),
                "group {} matches no file",
                g.id
            );
        }
        eprintln!("files per part: {per_part:?}");
        // The same recording in several files, and one subject's files, share a part.
        let part = |rel: &str| {
            s.group_of(&data.join(rel))
                .unwrap_or_else(|| panic!("{rel}"))
                .part
        };
        let same = [
            (
                "corpus/cmu/przestr_daz/data/02/02_01.bvh.gz",
                "corpus/cmu/cyun9601_asfamc/data/CMU/asfamc/subjects/02/02_01.amc.gz",
            ),
            (
                "corpus/cmu/przestr_daz/data/03/03_02.bvh.gz",
                "corpus/cmu/cyun9601_asfamc/data/CMU/asfamc/subjects/03/03_02.amc.gz",
            ),
            (
                "mocap/cmu/01_01.bvh",
                "corpus/cmu/cyun9601_asfamc/data/CMU/asfamc/subjects/01/01_01.amc.gz",
            ),
            ("mocap/cmu/asf_amc/01_01.amc", "mocap/cmu/01_01.bvh"),
            (
                "mocap/cmu/jumping_jacks_cmu.bvh",
                "corpus/cmu/przestr_daz/data/14/14_07.bvh.gz",
            ),
            (
                "smpl_motion/aistpp_gBR_sBM_cAll_d04_mBR0_ch01.pkl",
                "smpl_motion/momask_template_aistpp_gBR_smpl_skeleton.bvh",
            ),
            (
                "corpus/cmu/dragonforged_ccrig/All_BVH/subjects/005/005_02.bvh.gz",
                "corpus/cmu/przestr_daz/data/05/05_01.bvh.gz",
            ),
        ];
        for (a, b) in same {
            assert_eq!(part(a), part(b), "{a} / {b}");
        }
    }

    #[test]
    fn subjects_and_splits() {
        let p = |s: &str| PathBuf::from(s);
        let cases: Vec<(Option<Split>, Option<Split>)> = vec![
            (dip_imu_split(&p("DIP_IMU/s_09/01.pkl")), Some(Split::Test)),
            (dip_imu_split(&p("DIP_IMU/S_10/03.pkl")), Some(Split::Test)),
            (dip_imu_split(&p("DIP_IMU/somewhere/01.pkl")), None),
            (
                totalcapture_split(&p("TC/s4_acting1.pkl")),
                Some(Split::Test),
            ),
            (
                totalcapture_split(&p("TC/S5/walking2.pkl")),
                Some(Split::Test),
            ),
            (totalcapture_split(&p("TC/s6_x.pkl")), None),
            (
                Some(dip_nn_split(&p("imu_own_test.npz"))),
                Some(Split::Test),
            ),
            (
                Some(dip_nn_split(&p("imu_own_validation.npz"))),
                Some(Split::Validation),
            ),
            (
                Some(dip_nn_split(&p("imu_own_training.npz"))),
                Some(Split::Train),
            ),
        ];
        for (i, (got, want)) in cases.into_iter().enumerate() {
            assert_eq!(got, want, "case {i}");
        }
        assert_eq!(
            totalcapture_subject(&p("x/s1_freestyle3.pkl")).as_deref(),
            Some("s1")
        );
        let fine = dip_imu_split(&p("DIP_IMU/s_01/01.pkl")).unwrap();
        assert!(matches!(fine, Split::Train | Split::Validation));
    }

    /// The hash split is close to 70 / 30 over many names and stable.
    #[test]
    fn fine_tune_ratio() {
        let n = 2000;
        let train = (0..n)
            .filter(|i| fine_tune_split(&format!("totalcapture/s1/seq{i}")) == Split::Train)
            .count();
        let share = train as f64 / n as f64;
        assert!((share - FINE_TUNE_TRAIN_FRACTION).abs() < 0.03, "{share}");
        assert_eq!(fine_tune_split("a/b"), fine_tune_split("A/B"));
        // The actual TotalCapture fine-tuning part (subjects 1–3, 4 × 3 motions each).
        let mut counts = [0usize; 2];
        for s in 1..=3 {
            for m in ["acting", "freestyle", "rom", "walking"] {
                for k in 1..=3 {
                    let path = PathBuf::from(format!("s{s}_{m}{k}.pkl"));
                    match totalcapture_split(&path).unwrap() {
                        Split::Train => counts[0] += 1,
                        Split::Validation => counts[1] += 1,
                        Split::Test => unreachable!(),
                    }
                }
            }
        }
        eprintln!(
            "TotalCapture s1-s3: {} train / {} validation",
            counts[0], counts[1]
        );
        assert!(counts[1] > 0 && counts[0] > counts[1]);
    }

    #[test]
    fn split_names_round_trip() {
        for s in [Split::Train, Split::Validation, Split::Test] {
            assert_eq!(s.name().parse::<Split>().unwrap(), s);
        }
        assert!("dev".parse::<Split>().is_err());
    }
}
