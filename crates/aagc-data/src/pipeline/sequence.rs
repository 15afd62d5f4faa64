//! One sequence to network tensors: a 60 Hz motion on the SMPL skeleton and its IMU data
//! (virtual, or measured for real datasets) become the shard tensors and the manifest entry
//! ([`Prepared`]), after the checks every sequence passes (a valid motion of at least
//! [`MIN_FRAMES`] frames, IMU data of the same length, finite values). The step shared by
//! `aagc prepare` (virtual IMUs, `prepare::prepare_motion`), `aagc synth` and the real datasets
//! (measured IMUs, `datasets::measured::prepare_measured`); [`Split`] tags where a sequence
//! belongs.

use crate::pipeline::shard::{SequenceData, SequenceMeta};
use crate::{DataError, Result};
use aagc_body::imu::Imu;
use aagc_body::{Body, Motion};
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

/// A prepared sequence: the 60 Hz motion, its virtual IMUs, the tensors and the manifest entry.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// Manifest entry (`shard` is filled by the writer).
    pub meta: SequenceMeta,
    /// Tensors for the shard.
    pub data: SequenceData,
    /// The motion, 60 Hz, SMPL skeleton.
    pub motion: Motion,
    /// Its IMU data (virtual, or measured for real datasets).
    pub imu: Imu,
    /// Its built-in split, when the dataset has one.
    pub split: Option<Split>,
}

/// Fewest frames a sequence may have (the jerk metric needs 4; training windows far more).
pub const MIN_FRAMES: usize = 8;

/// Checks a 60 Hz motion before it becomes a sequence: valid ([`Motion::validate`]) and at least
/// [`MIN_FRAMES`] long; the error names `source`.
pub(crate) fn check_motion(source: &Path, motion: &Motion) -> Result<()> {
    if let Err(defect) = motion.validate() {
        return Err(DataError::invalid(
            source,
            format!("after retargeting: {defect}"),
        ));
    }
    if let Some((t, p)) = motion
        .pelvis
        .iter()
        .enumerate()
        .find(|(_, p)| p.amax() > crate::limits::MAX_POSITION_M)
    {
        return Err(DataError::invalid(
            source,
            format!(
                "frame {t} (60 Hz): the root is {:.3e} m from the origin, beyond {} m \
                 (aagc_data::limits::MAX_POSITION_M); check the length unit (--unit)",
                p.amax(),
                crate::limits::MAX_POSITION_M
            ),
        ));
    }
    if motion.frames() < MIN_FRAMES {
        return Err(DataError::invalid(
            source,
            format!(
                "only {} frames at 60 Hz; at least {MIN_FRAMES} are needed",
                motion.frames()
            ),
        ));
    }
    Ok(())
}

/// As `prepare::prepare_motion` (virtual IMUs) with given IMU data (measured, or synthesised
/// elsewhere, e.g. on SMPL mesh vertices): the network input is normalised from `imu`, the
/// target comes from `motion`. `imu` must have the motion's frame count.
pub fn prepare_with_imu(
    name: &str,
    source: &Path,
    format: &str,
    source_fps: f64,
    body: Body,
    motion: Motion,
    imu: Imu,
    notes: Vec<String>,
) -> Result<Prepared> {
    check_motion(source, &motion)?;
    if imu.frames() != motion.frames() {
        return Err(DataError::invalid(
            source,
            format!(
                "{} IMU frames for {} motion frames",
                imu.frames(),
                motion.frames()
            ),
        ));
    }
    let bad_acc = imu
        .acc
        .iter()
        .position(|a| a.iter().any(|v| !v.iter().all(|x| x.is_finite())));
    let bad_ori = imu
        .ori
        .iter()
        .position(|o| o.iter().any(|r| !r.iter().all(|x| x.is_finite())));
    if let Some(t) = bad_acc.or(bad_ori) {
        return Err(DataError::Frame {
            path: source.to_path_buf(),
            frame: t,
            msg: if bad_acc == Some(t) {
                "virtual acceleration is not finite".into()
            } else {
                "sensor orientation is not finite".into()
            },
        });
    }
    let data = SequenceData::from_motion(&motion, &imu);
    let meta = SequenceMeta {
        name: name.to_string(),
        source: source.display().to_string(),
        format: format.to_string(),
        source_fps,
        fps: motion.fps,
        frames: motion.frames(),
        seconds: motion.seconds(),
        body,
        acc_rms: imu.acc_rms(),
        shard: String::new(),
        notes,
        group: None,
        licence: None,
        gate: None,
    };
    Ok(Prepared {
        meta,
        data,
        motion,
        imu,
        split: None,
    })
}
