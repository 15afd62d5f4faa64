//! File discovery and the per-file pipeline of `aagc prepare`:
//! read → retarget to SMPL → quality gate ([`crate::pipeline::gate`], at the source rate) →
//! 60 Hz → virtual IMUs → acceleration check → network tensors.
//!
//! Discovery takes files and folders (walked recursively, sorted). Recognised files: `.bvh`;
//! `.amc` paired with its subject's `.asf` ([`crate::formats::asf::find_asf_for_amc`]); the
//! three also gzip-compressed (`.bvh.gz`, `.amc.gz`, `.asf.gz`, read through gzip; sequence
//! names drop the `.gz`; a compressed `.npz` or `.pkl` is skipped with the reason); `.npz`
//! with SMPL parameters (AMASS or AIST++ keys) or a DIP network file; `.pkl` / `.pickle` data
//! pickles (DIP-IMU, TotalCapture as DIP distributes it, DIP's synthetic set, SMPL parameters
//! such as AIST++'s `.pkl`), read by the safe reader
//! ([`crate::formats::pickle`]: nothing is executed). `.npz` and `.pkl` files are told apart by
//! their keys ([`Format`]; `--format` chooses the reader instead). `.asf` files are skeletons,
//! used through their `.amc` files; other extensions are listed as skipped with the reason. A
//! file that fails gives an error naming it and the reason; the other files are unaffected.
//!
//! Real IMU datasets (DIP-IMU, TotalCapture, DIP's files) keep their measured (or DIP-given)
//! sensor data ([`crate::datasets::measured`]); AMASS with an SMPL model
//! ([`PrepareOptions::smpl_model`]) gets the subject's shape and sensors on mesh vertices
//! ([`crate::datasets::amass`]). Every sequence gets its built-in split
//! ([`crate::datasets::splits`]); [`PrepareOptions::split`] keeps one part. Each sequence
//! becomes tensors in [`crate::pipeline::sequence`].

use crate::datasets::measured::MeasuredSequence;
use crate::datasets::splits;
use crate::datasets::{amass, dip, totalcapture};
use crate::formats::npz::Npz;
use crate::formats::smpl_model::SmplModel;
use crate::formats::{asf, bvh, pickle, smpl_npz};
use crate::pipeline::gate::{self, EdgeRest, GateOptions};
use crate::pipeline::jointmap::{self, JointMap};
use crate::pipeline::resample;
use crate::pipeline::retarget::{RetargetOptions, UnitSource, retarget};
use crate::pipeline::sequence::{Prepared, Split, check_motion, prepare_with_imu};
use crate::{DataError, Result, UpAxis};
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

/// What [`walk`] has seen: folders and files by their canonical path, so that symbolic links
/// (loops among them) lead to each folder and each file once.
#[derive(Default)]
struct Visited {
    dirs: HashSet<PathBuf>,
    files: HashSet<PathBuf>,
}

/// The files under `dir`, sorted per folder; links are followed, a folder or file reached a
/// second time (a link loop, two links to one place) is passed over, and anything that is not
/// a regular file or a folder (a FIFO, a socket, a device) is skipped with the reason.
fn walk(dir: &Path, seen: &mut Visited, d: &mut Discovery, out: &mut Vec<PathBuf>) {
    match std::fs::canonicalize(dir) {
        Ok(c) => {
            if !seen.dirs.insert(c) {
                d.skipped.push((
                    dir.to_path_buf(),
                    "folder already visited (a symbolic link loop or a second link)".into(),
                ));
                return;
            }
        }
        Err(e) => return d.errors.push(DataError::io(dir, e)),
    }
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) => return d.errors.push(DataError::io(dir, e)),
    };
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for p in paths {
        match std::fs::metadata(&p) {
            Ok(m) if m.is_dir() => walk(&p, seen, d, out),
            Ok(m) if m.is_file() => {
                let canonical = std::fs::canonicalize(&p).unwrap_or_else(|_| p.clone());
                if seen.files.insert(canonical) {
                    out.push(p);
                } else {
                    d.skipped
                        .push((p, "file already found through another link".into()));
                }
            }
            Ok(_) => d.skipped.push((
                p,
                "not a regular file (a FIFO, socket or device is not read)".into(),
            )),
            // A dangling link.
            Err(e) => d.errors.push(DataError::io(&p, e)),
        }
    }
}

/// The sequence name of a file: its path (relative to the input folder, or its name) without
/// `.gz` and the kind extension, `/`-separated.
fn sequence_stem(p: &Path) -> String {
    let stem = crate::source::motion_stem(p).unwrap_or_default();
    match p.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => dir.join(stem).to_string_lossy().replace('\\', "/"),
        None => stem,
    }
}

/// Finds the motion files among `inputs` (files or folders).
pub fn discover(inputs: &[PathBuf]) -> Discovery {
    let mut d = Discovery::default();
    let mut names = HashSet::new();
    let mut seen = Visited::default();
    for input in inputs {
        let mut paths = Vec::new();
        let base = if input.is_dir() {
            walk(input, &mut seen, &mut d, &mut paths);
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
            // `.bvh.gz`, `.amc.gz`, `.asf.gz` are read through gzip; a compressed npz or pickle
            // is not (its readers need random access).
            let ext = crate::source::motion_extension(&path);
            if crate::source::is_gzip(&path) && !matches!(ext.as_str(), "bvh" | "amc" | "asf") {
                let what = if ext.is_empty() {
                    "gzip file".to_string()
                } else {
                    format!(".{ext}.gz")
                };
                d.skipped.push((
                    path,
                    format!("{what}: only .bvh.gz, .amc.gz and .asf.gz are read compressed (decompress it first)"),
                ));
                continue;
            }
            let kind = match ext.as_str() {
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
                Some(rel) => sequence_stem(rel),
                None => crate::source::motion_stem(&path).unwrap_or_default(),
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
    /// Keep only sequences of this built-in split ([`splits`]); others are skipped.
    pub split: Option<Split>,
    /// Leave out files whose licence forbids commercial use (the real split's licences,
    /// [`splits::real_split`]); they are listed as skipped with the licence.
    pub commercial_only: bool,
    /// The data quality gate for motion files (mocap, SMPL parameters; [`gate`]): on, with
    /// the default low-pass cut-off, unless changed.
    pub gate: GateOptions,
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
            commercial_only: false,
            gate: GateOptions::default(),
        }
    }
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
///
/// Each file is isolated: a panic while reading or preparing it (a bug, never a property of a
/// valid file) becomes one `Failed` naming the file, and the other inputs go on.
pub fn prepare_input(file: &InputFile, opts: &PrepareOptions) -> Vec<Outcome> {
    aagc_body::isolate::catch(|| prepare_input_unguarded(file, opts)).unwrap_or_else(|text| {
        vec![Outcome::Failed(DataError::invalid(
            &file.path,
            format!(
                "internal error while preparing this file ({text}); the other inputs go on \
                 (please report it with the file)"
            ),
        ))]
    })
}

fn prepare_input_unguarded(file: &InputFile, opts: &PrepareOptions) -> Vec<Outcome> {
    let fail = |e: DataError| vec![Outcome::Failed(e)];
    match &file.kind {
        InputKind::Bvh | InputKind::AsfAmc { .. } => {
            keep_motion(file, opts, || prepare_mocap(file, opts))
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
                _ => keep_motion(file, opts, || prepare_smpl_params(file, opts, None)),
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
                return keep_motion(file, opts, || prepare_smpl_params(file, opts, Some(&value)));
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

/// [`keep`] for a motion file (mocap, SMPL parameters): its split is its group's part in the
/// committed real split ([`splits::real_split`]; files it does not name are training data), and
/// the group and its licence are recorded in the manifest entry. `prepare` gives one result
/// per sequence (the quality gate may split a file).
fn keep_motion(
    file: &InputFile,
    opts: &PrepareOptions,
    prepare: impl FnOnce() -> Result<Vec<Result<Prepared>>>,
) -> Vec<Outcome> {
    let real = splits::real_split();
    let group = real.group_of(&file.path);
    let split = group.map_or(Split::Train, |g| g.part);
    if opts.commercial_only
        && let Some((g, l)) = group.and_then(|g| Some((g, real.licence_of(g)?)))
        && !l.commercial
    {
        return vec![Outcome::Skipped {
            name: file.name.clone(),
            reason: format!("licence {} of group {} (commercial use only)", l.name, g.id),
        }];
    }
    let mut out = keep_all(file.name.clone(), Some(split), opts, prepare);
    if let Some(g) = group {
        for o in &mut out {
            if let Outcome::Prepared(p) = o {
                p.meta.group = Some(g.id.clone());
                p.meta.licence = Some(g.licence.clone());
            }
        }
    }
    out
}

/// Applies the split filter, then prepares (only when kept) and records the split.
fn keep(
    name: String,
    split: Option<Split>,
    opts: &PrepareOptions,
    prepare: impl FnOnce() -> Result<Prepared>,
) -> Vec<Outcome> {
    keep_all(name, split, opts, || prepare().map(|p| vec![Ok(p)]))
}

/// [`keep`] for a file that may give several sequences (one result each).
fn keep_all(
    name: String,
    split: Option<Split>,
    opts: &PrepareOptions,
    prepare: impl FnOnce() -> Result<Vec<Result<Prepared>>>,
) -> Vec<Outcome> {
    if let Some(want) = opts.split.filter(|w| split != Some(*w)) {
        let reason = match split {
            Some(s) => format!("split {s} (keeping {want})"),
            None => format!("no built-in split for this file (keeping {want})"),
        };
        return vec![Outcome::Skipped { name, reason }];
    }
    let results = match prepare() {
        Ok(r) => r,
        Err(e) => return vec![Outcome::Failed(e)],
    };
    results
        .into_iter()
        .map(|r| match r {
            Ok(mut p) => {
                if let Some(s) = split {
                    p.meta.notes.push(format!("split: {s}"));
                }
                p.split = split;
                Outcome::Prepared(Box::new(p))
            }
            Err(e) => Outcome::Failed(e),
        })
        .collect()
}

/// The quality gate on a motion at the source rate ([`gate::gate`]), then per kept piece 60 Hz,
/// IMUs by `synth`, the acceleration check ([`gate::check_acceleration`]) and the tensors. A
/// file split into several pieces gives sequences `NAME#p1`, `NAME#p2`, …; the gate's report
/// goes into each entry's `gate` field and notes. With the gate off ([`GateOptions::enabled`]),
/// the motion as read.
fn gated_sequences(
    file: &InputFile,
    format: &str,
    source_fps: f64,
    motion: &Motion,
    edge: EdgeRest,
    opts: &PrepareOptions,
    notes: Vec<String>,
    synth: impl Fn(&Motion) -> Result<Imu>,
) -> Result<Vec<Result<Prepared>>> {
    let finish = |name: &str, m: &Motion, notes: Vec<String>| -> Result<Prepared> {
        crate::limits::check_fps(m.fps, "the source")
            .and_then(|()| crate::limits::check_source_size(m.frames(), 1, m.fps))
            .map_err(|msg| DataError::invalid(&file.path, msg))?;
        let m = resample::to_target_fps(m);
        check_motion(&file.path, &m)?;
        let imu = synth(&m)?;
        prepare_with_imu(
            name, &file.path, format, source_fps, opts.body, m, imu, notes,
        )
    };
    if !opts.gate.enabled {
        let mut notes = notes;
        notes.push("quality gate off".into());
        return Ok(vec![finish(&file.name, motion, notes)]);
    }
    let pieces = gate::gate(&file.path, motion, edge, &opts.gate)?;
    let count = pieces.len();
    Ok(pieces
        .into_iter()
        .map(|piece| {
            let name = match piece.report.part {
                Some([k, _]) if count > 1 => format!("{}#p{k}", file.name),
                _ => file.name.clone(),
            };
            let mut notes = notes.clone();
            notes.extend(piece.report.notes());
            let mut p = finish(&name, &piece.motion, notes)?;
            gate::check_acceleration(&file.path, &name, &p.meta.acc_rms)?;
            p.meta.gate = Some(piece.report);
            Ok(p)
        })
        .collect())
}

fn measured_sequence(
    name: &str,
    path: &Path,
    label: &str,
    opts: &PrepareOptions,
    seq: MeasuredSequence,
) -> Result<Prepared> {
    crate::datasets::measured::prepare_measured(name, path, label, opts.body, seq)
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
) -> Result<Vec<Result<Prepared>>> {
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
        let edge = gate::smpl_edge_rest(&m);
        return gated_sequences(file, label, info.fps, &m, edge, opts, notes, |motion| {
            model.synthesize(&betas, motion, opts.smoothing)
        });
    }
    let (m, info) = read(&Skeleton::smpl(opts.body))?;
    notes.push(format!("{:?} {what}", info.kind));
    if info.betas.is_some() {
        notes.push("betas recorded in the file are not applied (mean-shape skeleton; pass --smpl-model to apply them)".into());
    }
    let edge = gate::smpl_edge_rest(&m);
    gated_sequences(file, label, info.fps, &m, edge, opts, notes, |motion| {
        Ok(imu::synthesize(motion, opts.smoothing))
    })
}

fn prepare_mocap(file: &InputFile, opts: &PrepareOptions) -> Result<Vec<Result<Prepared>>> {
    let mut notes = Vec::new();
    let (motion, format, source_fps, edge) = match &file.kind {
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
            notes.push(report.alignment.clone());
            if report.reference_frames_dropped > 0 {
                notes.push(format!(
                    "{} reference frame(s) dropped (joint map {})",
                    report.reference_frames_dropped, map.name
                ));
            }
            let edge = gate::source_edge_rest(&src, &map);
            (m, src.format, src.fps, edge)
        }
        _ => return Err(DataError::invalid(&file.path, "not BVH or ASF/AMC")),
    };
    gated_sequences(file, format, source_fps, &motion, edge, opts, notes, |m| {
        Ok(imu::synthesize(m, opts.smoothing))
    })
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
