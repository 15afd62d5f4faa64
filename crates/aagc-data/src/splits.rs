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

use std::path::Path;
use std::str::FromStr;

/// Where a sequence belongs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training (fine-tuning for real data).
    Train,
    /// Validation during (fine-)training.
    Validation,
    /// Held-out test set (the paper's Table 1).
    Test,
}

impl Split {
    /// `train`, `validation` or `test`.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
        }
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "train" => Ok(Split::Train),
            "validation" | "val" => Ok(Split::Validation),
            "test" => Ok(Split::Test),
            _ => Err(format!("unknown split `{s}` (train, validation, test)")),
        }
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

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
