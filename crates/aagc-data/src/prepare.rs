//! File discovery and the per-file pipeline of `aagc prepare`:
//! read → retarget to SMPL → 60 Hz → virtual IMUs → network tensors.
//!
//! Discovery takes files and folders (walked recursively, sorted). Recognised files: `.bvh`;
//! `.amc` paired with its subject's `.asf` ([`crate::asf::find_asf_for_amc`]); `.npz` with SMPL
//! parameters (AMASS or AIST++ keys). `.asf` files are skeletons, used through their `.amc`
//! files; other extensions are listed as skipped with the reason. A file that fails gives an
//! error naming it and the reason; the other files are unaffected.

use crate::jointmap::{self, JointMap};
use crate::retarget::{RetargetOptions, UnitSource, retarget};
use crate::shard::{SequenceData, SequenceMeta};
use crate::{DataError, Result, UpAxis, asf, bvh, resample, smpl_npz};
use aagc_body::imu::{self, Imu};
use aagc_body::{Body, Motion, Skeleton};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// What kind of motion file an input is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum InputKind {
    /// A BVH file.
    Bvh,
    /// A CMU AMC motion with its ASF skeleton.
    AsfAmc {
        /// The skeleton file.
        asf: PathBuf,
    },
    /// An SMPL-parameter npz (AMASS or AIST++ keys).
    SmplNpz,
}

/// One motion file to prepare.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InputFile {
    /// The file.
    pub path: PathBuf,
    /// Its kind.
    pub kind: InputKind,
    /// The sequence name: the path relative to the input argument it was found under, without
    /// extension (a file given directly: its stem).
    pub name: String,
}

/// The result of [`discover`].
#[derive(Debug, Default)]
pub struct Discovery {
    /// Motion files, in order.
    pub files: Vec<InputFile>,
    /// Files passed over, with the reason (not errors).
    pub skipped: Vec<(PathBuf, String)>,
    /// Inputs that cannot be used (missing path, unreadable folder, `.amc` without `.asf`).
    pub errors: Vec<DataError>,
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>, errors: &mut Vec<DataError>) {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) => return errors.push(DataError::io(dir, e)),
    };
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for p in paths {
        if p.is_dir() {
            walk(&p, out, errors);
        } else {
            out.push(p);
        }
    }
}

fn extension(p: &Path) -> String {
    p.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// Finds the motion files among `inputs` (files or folders).
pub fn discover(inputs: &[PathBuf]) -> Discovery {
    let mut d = Discovery::default();
    let mut names = HashSet::new();
    for input in inputs {
        let mut paths = Vec::new();
        let base = if input.is_dir() {
            walk(input, &mut paths, &mut d.errors);
            Some(input.as_path())
        } else if input.exists() {
            paths.push(input.clone());
            None
        } else {
            d.errors
                .push(DataError::invalid(input, "no such file or folder"));
            continue;
        };
        for path in paths {
            let kind = match extension(&path).as_str() {
                "bvh" => InputKind::Bvh,
                "npz" => InputKind::SmplNpz,
                "amc" => match asf::find_asf_for_amc(&path) {
                    Some(asf) => InputKind::AsfAmc { asf },
                    None => {
                        d.errors.push(DataError::invalid(
                            &path,
                            "no ASF skeleton found beside it (expected <subject>.asf for <subject>_<trial>.amc, or a single .asf in the folder)",
                        ));
                        continue;
                    }
                },
                "asf" => {
                    d.skipped.push((
                        path,
                        "ASF skeleton: read together with its .amc motions".into(),
                    ));
                    continue;
                }
                "pkl" | "pickle" => {
                    d.skipped.push((path, "Python pickle: not read (pickles are never executed; a safe reader for the DIP-IMU/TotalCapture pickles is planned)".into()));
                    continue;
                }
                "" => {
                    d.skipped.push((path, "no file extension".into()));
                    continue;
                }
                other => {
                    d.skipped.push((
                        path,
                        format!(
                            "unsupported extension .{other} (supported: .bvh, .amc + .asf, .npz)"
                        ),
                    ));
                    continue;
                }
            };
            let stem = match base.and_then(|b| path.strip_prefix(b).ok()) {
                Some(rel) => rel.with_extension("").to_string_lossy().replace('\\', "/"),
                None => path
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default(),
            };
            let mut name = stem.clone();
            let mut k = 2;
            while !names.insert(name.clone()) {
                name = format!("{stem}#{k}");
                k += 1;
            }
            d.files.push(InputFile { path, kind, name });
        }
    }
    d
}

/// Options of [`prepare_file`].
#[derive(Clone, Debug)]
pub struct PrepareOptions {
    /// The SMPL body the motion is put on.
    pub body: Body,
    /// Joint maps tried for BVH files, in order of preference (user maps first, then built-in).
    pub joint_maps: Vec<JointMap>,
    /// Metres per source unit for BVH / ASF (overrides map and detection).
    pub unit_m: Option<f64>,
    /// Up axis of BVH sources (overrides map and detection).
    pub up: Option<UpAxis>,
    /// Acceleration smoothing n of the virtual IMUs.
    pub smoothing: usize,
}

impl Default for PrepareOptions {
    fn default() -> Self {
        PrepareOptions {
            body: Body::Neutral,
            joint_maps: jointmap::builtin(),
            unit_m: None,
            up: None,
            smoothing: imu::DEFAULT_SMOOTHING,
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
    /// Its virtual IMUs.
    pub imu: Imu,
}

/// Fewest frames a sequence may have (the jerk metric needs 4; training windows far more).
pub const MIN_FRAMES: usize = 8;

/// Turns a 60 Hz motion into a prepared sequence with virtual IMUs; checks the result.
pub fn prepare_motion(
    name: &str,
    source: &Path,
    format: &str,
    source_fps: f64,
    body: Body,
    motion: Motion,
    smoothing: usize,
    notes: Vec<String>,
) -> Result<Prepared> {
    if let Err(defect) = motion.validate() {
        return Err(DataError::invalid(
            source,
            format!("after retargeting: {defect}"),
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
    let imu = imu::synthesize(&motion, smoothing);
    if let Some(t) = imu
        .acc
        .iter()
        .position(|a| a.iter().any(|v| !v.iter().all(|x| x.is_finite())))
    {
        return Err(DataError::Frame {
            path: source.to_path_buf(),
            frame: t,
            msg: "virtual acceleration is not finite".into(),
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
    };
    Ok(Prepared {
        meta,
        data,
        motion,
        imu,
    })
}

/// Reads, retargets, resamples and synthesises one file.
pub fn prepare_file(file: &InputFile, opts: &PrepareOptions) -> Result<Prepared> {
    let skeleton = Skeleton::smpl(opts.body);
    let mut notes = Vec::new();
    let (motion, format, source_fps) = match &file.kind {
        InputKind::SmplNpz => {
            let (m, info) = smpl_npz::read_smpl_npz(&file.path, &skeleton)?;
            notes.push(format!("{:?} SMPL parameters", info.kind));
            if info.betas.is_some() {
                notes.push(
                    "betas recorded in the file are not applied (mean-shape skeleton)".into(),
                );
            }
            (m, "smpl-npz", info.fps)
        }
        InputKind::Bvh | InputKind::AsfAmc { .. } => {
            let (src, map) = match &file.kind {
                InputKind::AsfAmc { asf } => {
                    let src = asf::read_asf_amc(asf, &file.path)?;
                    let map = opts
                        .joint_maps
                        .iter()
                        .find(|m| m.name == "cmu_asf_amc")
                        .or_else(|| jointmap::detect(&src.skeleton, &opts.joint_maps))
                        .cloned();
                    (src, map)
                }
                _ => {
                    let src = bvh::read_bvh(&file.path)?;
                    let map = jointmap::detect(&src.skeleton, &opts.joint_maps).cloned();
                    (src, map)
                }
            };
            let Some(map) = map else {
                let shown: Vec<&str> = src
                    .skeleton
                    .names
                    .iter()
                    .take(12)
                    .map(String::as_str)
                    .collect();
                return Err(DataError::invalid(
                    &file.path,
                    format!(
                        "no joint map fits its joint names ({}{}); pass --joint-map FILE (see README, 'Joint maps')",
                        shown.join(", "),
                        if src.skeleton.len() > 12 { ", …" } else { "" }
                    ),
                ));
            };
            let ropts = RetargetOptions {
                body: opts.body,
                unit_m: opts.unit_m,
                up: opts.up,
            };
            let (m, report) = retarget(&src, &map, &ropts)?;
            notes.push(format!("joint map {}", map.name));
            notes.push(format!(
                "unit {:.6} m ({}), {:?}-up, source height {:.2} m",
                report.unit_m,
                match report.unit_source {
                    UnitSource::Given => "given",
                    UnitSource::Map => "from the joint map",
                    UnitSource::Detected => "detected",
                },
                report.up,
                report.source_height_m
            ));
            if report.reference_frames_dropped > 0 {
                notes.push(format!(
                    "{} reference frame(s) dropped",
                    report.reference_frames_dropped
                ));
            }
            (m, src.format, src.fps)
        }
    };
    let motion = resample::to_target_fps(&motion);
    prepare_motion(
        &file.name,
        &file.path,
        format,
        source_fps,
        opts.body,
        motion,
        opts.smoothing,
        notes,
    )
}
