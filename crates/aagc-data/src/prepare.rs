//! File discovery and the per-file pipeline of `aagc prepare`:
//! read → retarget to SMPL → 60 Hz → virtual IMUs → network tensors.
//!
//! Discovery takes files and folders (walked recursively, sorted). Recognised files: `.bvh`;
//! `.amc` paired with its subject's `.asf` ([`crate::asf::find_asf_for_amc`]); `.npz` with SMPL
//! parameters (AMASS or AIST++ keys) or a DIP network file; `.pkl` / `.pickle` data pickles
//! (DIP-IMU, TotalCapture as DIP distributes it, DIP's synthetic set, SMPL parameters such as
//! AIST++'s `.pkl`), read by the safe reader
//! ([`crate::pickle`]: nothing is executed). `.npz` and `.pkl` files are told apart by their keys
//! ([`Format`]; `--format` chooses the reader instead). `.asf` files are skeletons, used through
//! their `.amc` files; other extensions are listed as skipped with the reason. A file that fails
//! gives an error naming it and the reason; the other files are unaffected.
//!
//! Real IMU datasets (DIP-IMU, TotalCapture, DIP's files) keep their measured (or DIP-given)
//! sensor data ([`crate::measured`]); AMASS with an SMPL model ([`PrepareOptions::smpl_model`])
//! gets the subject's shape and sensors on mesh vertices ([`crate::amass`]). Every sequence gets
//! its built-in split ([`crate::splits`]); [`PrepareOptions::split`] keeps one part.

use crate::jointmap::{self, JointMap};
use crate::measured::MeasuredSequence;
use crate::npz::Npz;
use crate::retarget::{RetargetOptions, UnitSource, retarget};
use crate::shard::{SequenceData, SequenceMeta};
use crate::smpl_model::SmplModel;
use crate::splits::{self, Split};
use crate::{
    DataError, Result, UpAxis, amass, asf, bvh, dip, pickle, resample, smpl_npz, totalcapture,
};
use aagc_body::imu::{self, Imu};
use aagc_body::{Body, Motion, Skeleton};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;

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
    /// An npz: SMPL parameters (AMASS or AIST++ keys) or a DIP network file.
    SmplNpz,
    /// A data pickle (DIP-IMU, TotalCapture, DIP synthetic), read safely.
    Pickle,
}

/// The readers of `.npz` and `.pkl` files (chosen by the keys, or by `--format`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// SMPL parameters (`.npz`): AMASS (`poses`, `trans`, …) or AIST++ (`smpl_poses`, …).
    SmplParams,
    /// A DIP network file (`.npz`: `orientation`, `acceleration`, `smpl_pose`).
    DipNn,
    /// A DIP-IMU raw recording (`.pkl`: `imu_ori`, `imu_acc`, `gt`).
    DipImu,
    /// DIP's synthetic set (`.pkl`: `ori`, `acc`, `poses`).
    DipSynthetic,
    /// TotalCapture as DIP distributes it (`.pkl`: `ori`, `acc`, `gt`).
    TotalCapture,
}

impl Format {
    /// Every format.
    pub const ALL: [Format; 5] = [
        Format::SmplParams,
        Format::DipNn,
        Format::DipImu,
        Format::DipSynthetic,
        Format::TotalCapture,
    ];

    /// The `--format` name: `amass`, `dip-nn`, `dip-imu`, `dip-synthetic`, `totalcapture`.
    pub fn name(self) -> &'static str {
        match self {
            Format::SmplParams => "amass",
            Format::DipNn => "dip-nn",
            Format::DipImu => "dip-imu",
            Format::DipSynthetic => "dip-synthetic",
            Format::TotalCapture => "totalcapture",
        }
    }

    /// Whether the format's files are pickles (else npz).
    pub fn is_pickle(self) -> bool {
        matches!(
            self,
            Format::DipImu | Format::DipSynthetic | Format::TotalCapture
        )
    }
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Format::ALL
            .into_iter()
            .find(|f| {
                f.name().eq_ignore_ascii_case(s)
                    || (s.eq_ignore_ascii_case("aistpp") && *f == Format::SmplParams)
            })
            .ok_or_else(|| {
                let names: Vec<&str> = Format::ALL.iter().map(|f| f.name()).collect();
                format!("unknown format `{s}` ({})", names.join(", "))
            })
    }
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
                "pkl" | "pickle" => InputKind::Pickle,
                "" => {
                    d.skipped.push((path, "no file extension".into()));
                    continue;
                }
                other => {
                    d.skipped.push((
                        path,
                        format!(
                            "unsupported extension .{other} (supported: .bvh, .amc + .asf, .npz, .pkl)"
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
    /// The reader for `.npz` / `.pkl` files of this format's kind (else told by the keys).
    pub format: Option<Format>,
    /// An SMPL model: AMASS / AIST++ motions get the file's shape and mesh-vertex sensors.
    pub smpl_model: Option<Arc<SmplModel>>,
    /// Keep only sequences of this built-in split ([`crate::splits`]); others are skipped.
    pub split: Option<Split>,
}

impl Default for PrepareOptions {
    fn default() -> Self {
        PrepareOptions {
            body: Body::Neutral,
            joint_maps: jointmap::builtin(),
            unit_m: None,
            up: None,
            smoothing: imu::DEFAULT_SMOOTHING,
            format: None,
            smpl_model: None,
            split: None,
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

/// The result for one sequence of an input file ([`prepare_input`]).
#[derive(Debug)]
pub enum Outcome {
    /// Prepared.
    Prepared(Box<Prepared>),
    /// Left out on purpose (another split), with the reason.
    Skipped {
        /// Sequence name.
        name: String,
        /// Why.
        reason: String,
    },
    /// Could not be prepared.
    Failed(DataError),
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
    check_motion(source, &motion)?;
    let imu = imu::synthesize(&motion, smoothing);
    prepare_with_imu(name, source, format, source_fps, body, motion, imu, notes)
}

fn check_motion(source: &Path, motion: &Motion) -> Result<()> {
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
    Ok(())
}

/// As [`prepare_motion`] with given IMU data (measured, or synthesised elsewhere, e.g. on
/// SMPL mesh vertices): the network input is normalised from `imu`, the target comes from
/// `motion`. `imu` must have the motion's frame count.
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
    };
    Ok(Prepared {
        meta,
        data,
        motion,
        imu,
        split: None,
    })
}

/// Reads, retargets, resamples and synthesises one file holding one sequence (every format
/// but the DIP network files, which hold many: use [`prepare_input`]). Ignores
/// [`PrepareOptions::split`].
pub fn prepare_file(file: &InputFile, opts: &PrepareOptions) -> Result<Prepared> {
    let opts = PrepareOptions {
        split: None,
        ..opts.clone()
    };
    let mut out = prepare_input(file, &opts);
    if out.len() != 1 {
        return Err(DataError::invalid(
            &file.path,
            format!("holds {} sequences; use prepare_input", out.len()),
        ));
    }
    match out.pop() {
        Some(Outcome::Prepared(p)) => Ok(*p),
        Some(Outcome::Failed(e)) => Err(e),
        _ => Err(DataError::invalid(&file.path, "skipped")),
    }
}

/// Reads and prepares every sequence of one input file (one for most formats; one per element
/// for DIP network files), with its built-in split; sequences of other splits than
/// [`PrepareOptions::split`] are [`Outcome::Skipped`]. A file that cannot be read at all gives
/// one [`Outcome::Failed`].
pub fn prepare_input(file: &InputFile, opts: &PrepareOptions) -> Vec<Outcome> {
    let fail = |e: DataError| vec![Outcome::Failed(e)];
    match &file.kind {
        InputKind::Bvh | InputKind::AsfAmc { .. } => {
            keep(file.name.clone(), Some(Split::Train), opts, || {
                prepare_mocap(file, opts)
            })
        }
        InputKind::SmplNpz => {
            let forced = opts.format.filter(|f| !f.is_pickle());
            let format = match forced {
                Some(f) => f,
                None => match Npz::open(&file.path) {
                    Err(e) => return fail(e),
                    Ok(npz) => match detect_npz(&npz) {
                        Ok(f) => f,
                        Err(e) => return fail(e),
                    },
                },
            };
            match format {
                Format::DipNn => prepare_dip_nn(file, opts),
                _ => keep(file.name.clone(), Some(Split::Train), opts, || {
                    prepare_smpl_params(file, opts, None)
                }),
            }
        }
        InputKind::Pickle => {
            let forced = opts
                .format
                .filter(|f| f.is_pickle() || *f == Format::SmplParams);
            let value = match pickle::load_file(&file.path, &[]) {
                Ok(v) => v,
                Err(e) => return fail(e),
            };
            let format = match forced {
                Some(f) => f,
                None => match detect_pickle(&file.path, &value) {
                    Ok(f) => f,
                    Err(e) => return fail(e),
                },
            };
            if format == Format::SmplParams {
                return keep(file.name.clone(), Some(Split::Train), opts, || {
                    prepare_smpl_params(file, opts, Some(&value))
                });
            }
            let skeleton = Skeleton::smpl(opts.body);
            let (split, label) = match format {
                Format::DipImu => (splits::dip_imu_split(&file.path), "dip-imu-pkl"),
                Format::TotalCapture => {
                    (splits::totalcapture_split(&file.path), "totalcapture-pkl")
                }
                _ => (Some(Split::Train), "dip-synthetic-pkl"),
            };
            keep(file.name.clone(), split, opts, || {
                let seq = match format {
                    Format::DipImu => dip::read_dip_imu(&file.path, &value, &skeleton)?,
                    Format::TotalCapture => {
                        totalcapture::read_totalcapture(&file.path, &value, &skeleton)?
                    }
                    _ => dip::read_dip_synthetic(&file.path, &value, &skeleton)?,
                };
                measured_sequence(&file.name, &file.path, label, opts, seq)
            })
        }
    }
}

/// Applies the split filter, then prepares (only when kept) and records the split.
fn keep(
    name: String,
    split: Option<Split>,
    opts: &PrepareOptions,
    prepare: impl FnOnce() -> Result<Prepared>,
) -> Vec<Outcome> {
    if let Some(want) = opts.split.filter(|w| split != Some(*w)) {
        let reason = match split {
            Some(s) => format!("split {s} (keeping {want})"),
            None => format!("no built-in split for this file (keeping {want})"),
        };
        return vec![Outcome::Skipped { name, reason }];
    }
    vec![match prepare() {
        Ok(mut p) => {
            if let Some(s) = split {
                p.meta.notes.push(format!("split: {s}"));
            }
            p.split = split;
            Outcome::Prepared(Box::new(p))
        }
        Err(e) => Outcome::Failed(e),
    }]
}

fn measured_sequence(
    name: &str,
    path: &Path,
    label: &str,
    opts: &PrepareOptions,
    seq: MeasuredSequence,
) -> Result<Prepared> {
    crate::measured::prepare_measured(name, path, label, opts.body, seq)
}

/// Which npz reader a file's keys call for.
pub fn detect_npz(npz: &Npz) -> Result<Format> {
    let has = |k: &str| npz.has(k);
    if has("poses") || has("smpl_poses") {
        Ok(Format::SmplParams)
    } else if has("orientation") && has("acceleration") && has("smpl_pose") {
        Ok(Format::DipNn)
    } else if has("v_template") {
        Err(DataError::invalid(
            npz.path(),
            "an SMPL model file, not motion: pass it as --smpl-model",
        ))
    } else {
        Err(DataError::Key {
            path: npz.path().to_path_buf(),
            key: "poses".into(),
            msg: format!(
                "not a known npz: neither SMPL parameters (`poses` or `smpl_poses`) nor a DIP network file (`orientation`, `acceleration`, `smpl_pose`); keys: [{}]",
                npz.keys().join(", ")
            ),
        })
    }
}

/// Which pickle reader a loaded pickle's keys call for.
pub fn detect_pickle(path: &Path, v: &pickle::PyValue) -> Result<Format> {
    let has = |k: &str| v.get(k).is_some();
    if has("imu_ori") || has("imu_acc") {
        Ok(Format::DipImu)
    } else if has("ori") && has("acc") && has("gt") {
        Ok(Format::TotalCapture)
    } else if has("ori") && has("acc") && has("poses") {
        Ok(Format::DipSynthetic)
    } else if amass::is_smpl_params_pickle(v) {
        Ok(Format::SmplParams)
    } else if has("v_template") {
        Err(DataError::invalid(
            path,
            "an SMPL model file, not motion: pass it as --smpl-model",
        ))
    } else {
        Err(DataError::invalid(
            path,
            format!(
                "not a known data pickle (DIP-IMU: imu_ori, imu_acc, gt; TotalCapture: ori, acc, gt; DIP synthetic: ori, acc, poses; SMPL parameters: poses, trans or smpl_poses, smpl_trans); it holds a {}{}",
                v.type_name(),
                match v.keys() {
                    k if k.is_empty() => String::new(),
                    k => format!(" with keys [{}]", k.join(", ")),
                }
            ),
        ))
    }
}

fn prepare_dip_nn(file: &InputFile, opts: &PrepareOptions) -> Vec<Outcome> {
    let split = splits::dip_nn_split(&file.path);
    if let Some(want) = opts.split.filter(|w| *w != split) {
        return vec![Outcome::Skipped {
            name: file.name.clone(),
            reason: format!("split {split} (keeping {want})"),
        }];
    }
    let skeleton = Skeleton::smpl(opts.body);
    match dip::read_dip_nn(&file.path, &skeleton) {
        Err(e) => vec![Outcome::Failed(e)],
        Ok(seqs) => seqs
            .into_iter()
            .map(|(i, seq)| {
                let name = format!("{}/{i:03}", file.name);
                keep(name.clone(), Some(split), opts, || {
                    measured_sequence(&name, &file.path, "dip-nn-npz", opts, seq)
                })
                .pop()
                .expect("one outcome")
            })
            .collect(),
    }
}

/// SMPL parameters (npz, or a pickled dict when `dict` is given) → prepared sequence; with a
/// model, shaped skeleton and mesh-vertex sensors.
fn prepare_smpl_params(
    file: &InputFile,
    opts: &PrepareOptions,
    dict: Option<&pickle::PyValue>,
) -> Result<Prepared> {
    let (label, what) = match dict {
        Some(_) => ("smpl-pkl", "SMPL parameters (pickle)"),
        None => ("smpl-npz", "SMPL parameters"),
    };
    let read = |s: &Skeleton| match dict {
        Some(d) => amass::read_smpl_params_pickle(&file.path, d, s),
        None => smpl_npz::read_smpl_npz(&file.path, s),
    };
    let mut notes = Vec::new();
    if let Some(model) = &opts.smpl_model {
        let (m, info) = read(&Skeleton::smpl(Body::Neutral))?;
        let (m, betas) = amass::apply_shape(m, &info, model)?;
        notes.push(format!("{:?} {what}", info.kind));
        notes.push(format!(
            "skeleton and sensor vertices {:?} from SMPL model {} with {} of the file's {} betas",
            model.sensor_vertices,
            model.source.display(),
            model.num_betas.min(info.betas.as_ref().map_or(0, Vec::len)),
            info.betas.as_ref().map_or(0, Vec::len),
        ));
        let motion = resample::to_target_fps(&m);
        check_motion(&file.path, &motion)?;
        let imu = model.synthesize(&betas, &motion, opts.smoothing)?;
        return prepare_with_imu(
            &file.name, &file.path, label, info.fps, opts.body, motion, imu, notes,
        );
    }
    let (m, info) = read(&Skeleton::smpl(opts.body))?;
    notes.push(format!("{:?} {what}", info.kind));
    if info.betas.is_some() {
        notes.push("betas recorded in the file are not applied (mean-shape skeleton; pass --smpl-model to apply them)".into());
    }
    let motion = resample::to_target_fps(&m);
    prepare_motion(
        &file.name,
        &file.path,
        label,
        info.fps,
        opts.body,
        motion,
        opts.smoothing,
        notes,
    )
}

fn prepare_mocap(file: &InputFile, opts: &PrepareOptions) -> Result<Prepared> {
    let mut notes = Vec::new();
    let (motion, format, source_fps) = match &file.kind {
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
        _ => return Err(DataError::invalid(&file.path, "not BVH or ASF/AMC")),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn fixtures() -> PathBuf {
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures"))
    }

    fn run(dir: &Path, opts: &PrepareOptions) -> (Vec<Prepared>, Vec<String>, Vec<DataError>) {
        let d = discover(&[dir.to_path_buf()]);
        assert!(d.errors.is_empty(), "{:?}", d.errors);
        let (mut ok, mut skipped, mut failed) = (vec![], vec![], vec![]);
        for f in &d.files {
            for o in prepare_input(f, opts) {
                match o {
                    Outcome::Prepared(p) => ok.push(*p),
                    Outcome::Skipped { name, .. } => skipped.push(name),
                    Outcome::Failed(e) => failed.push(e),
                }
            }
        }
        (ok, skipped, failed)
    }

    /// Every fixture of every format is found, read by the reader its keys call for, and
    /// prepared with its split; `--split test` keeps exactly the test subjects.
    #[test]
    fn fixture_datasets_prepare_with_splits() {
        let dir = fixtures().join("datasets");
        let (ok, skipped, failed) = run(&dir, &PrepareOptions::default());
        assert!(failed.is_empty(), "{failed:?}");
        assert!(skipped.is_empty());
        let got: Vec<(String, String, Option<Split>, usize)> = ok
            .iter()
            .map(|p| {
                (
                    p.meta.name.clone(),
                    p.meta.format.clone(),
                    p.split,
                    p.meta.frames,
                )
            })
            .collect();
        for g in &got {
            eprintln!("{g:?}");
        }
        let find = |n: &str| {
            got.iter()
                .find(|g| g.0 == n)
                .unwrap_or_else(|| panic!("{n} missing: {got:?}"))
        };
        assert_eq!(
            find("amass/CMU/01/01_01_poses").3,
            12,
            "120 fps -> every second frame"
        );
        assert_eq!(find("dip_imu/s_09/05").2, Some(Split::Test));
        assert_eq!(find("dip_imu/s_09/05").1, "dip-imu-pkl");
        assert_eq!(find("dip_imu/s_01/01").3, 18, "30 frames minus 2 x 6");
        assert!(matches!(
            find("dip_imu/s_01/01").2,
            Some(Split::Train | Split::Validation)
        ));
        assert_eq!(
            find("dip_nn/imu_own_validation/000").2,
            Some(Split::Validation)
        );
        assert_eq!(find("dip_nn/imu_own_validation/001").3, 16);
        assert_eq!(
            find("dip_synthetic/AMASS_CMU/01_01_poses").1,
            "dip-synthetic-pkl"
        );
        assert_eq!(find("totalcapture/s4_acting1").2, Some(Split::Test));
        assert_eq!(find("totalcapture/s1_walking1").3, 24);
        assert_eq!(got.len(), 8);
        let gap_notes = &ok
            .iter()
            .find(|p| p.meta.name == "dip_imu/s_01/01")
            .unwrap()
            .meta
            .notes;
        assert!(
            gap_notes
                .iter()
                .any(|n| n.contains("missing IMU values filled")),
            "{gap_notes:?}"
        );

        let test_only = PrepareOptions {
            split: Some(Split::Test),
            ..PrepareOptions::default()
        };
        let (ok, skipped, failed) = run(&dir, &test_only);
        assert!(failed.is_empty());
        let mut names: Vec<&str> = ok.iter().map(|p| p.meta.name.as_str()).collect();
        names.sort();
        assert_eq!(names, vec!["dip_imu/s_09/05", "totalcapture/s4_acting1"]);
        assert_eq!(
            skipped.len(),
            5,
            "the DIP network file is skipped whole: {skipped:?}"
        );
    }

    /// `--format` forces a reader: a DIP-IMU pickle read as TotalCapture fails naming the key.
    #[test]
    fn forced_format_reads_with_that_reader() {
        let path = fixtures().join("datasets/dip_imu/s_09/05.pkl");
        let file = InputFile {
            path: path.clone(),
            kind: InputKind::Pickle,
            name: "x".into(),
        };
        let opts = PrepareOptions {
            format: Some(Format::TotalCapture),
            ..PrepareOptions::default()
        };
        match prepare_input(&file, &opts).pop() {
            Some(Outcome::Failed(DataError::Key { key, .. })) => assert_eq!(key, "ori"),
            other => panic!("{other:?}"),
        }
        assert_eq!("dip-imu".parse::<Format>().unwrap(), Format::DipImu);
        assert!("csv".parse::<Format>().unwrap_err().contains("dip-nn"));
    }

    /// Acceptance: a truncated file, wrong keys, a wrong shape, too many NaN and pickles naming
    /// `os.system` are each rejected with an error naming the file and the key or global; the
    /// pickle's command (creating a file) never runs.
    #[test]
    fn bad_fixtures_are_rejected_by_name() {
        const CANARY: &str = "/tmp/aagc_fixture_canary_must_not_exist";
        let _ = std::fs::remove_file(CANARY);
        let dir = fixtures().join("bad");
        let (ok, _, failed) = run(&dir, &PrepareOptions::default());
        assert!(
            ok.is_empty(),
            "{:?}",
            ok.iter().map(|p| &p.meta.name).collect::<Vec<_>>()
        );
        let msgs: Vec<String> = failed.iter().map(|e| e.to_string()).collect();
        for m in &msgs {
            eprintln!("{m}");
        }
        let expect = [
            ("truncated.pkl", "truncated at byte"),
            ("wrong_keys.pkl", "`imu_ori`: missing"),
            ("wrong_shape.pkl", "`imu_ori`: shape [16, 17, 3]"),
            ("long_gap.pkl", "frames 10..21 (12 frames) are missing"),
            ("evil_os_system.pkl", "refused global `os.system`"),
            ("wrong_shape.npz", "`orientation`: sequence 0"),
        ];
        for (file, what) in expect {
            assert!(
                msgs.iter().any(|m| m.contains(file) && m.contains(what)),
                "no error for {file} saying `{what}`:\n{}",
                msgs.join("\n")
            );
        }
        assert_eq!(msgs.len(), expect.len());
        let evil = fixtures().join("pickle/evil_nested.pkl");
        let e = pickle::load_file(&evil, &[]).unwrap_err().to_string();
        assert!(e.contains("posix.system") || e.contains("os.system"), "{e}");
        assert!(!Path::new(CANARY).exists(), "a pickle's payload ran");
    }
}
