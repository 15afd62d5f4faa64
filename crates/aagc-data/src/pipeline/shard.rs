//! The dataset format: safetensors shards plus a `manifest.json`, written by [`DatasetWriter`]
//! and read by [`Dataset`].
//!
//! A dataset is a directory:
//! ```text
//! manifest.json              Manifest (pretty JSON), written last
//! shard-00000.safetensors    tensors of sequences 0..k
//! shard-00001.safetensors    …
//! ```
//! Each sequence `i` has six F32 tensors named `<i:06>/<field>` (e.g. `000012/x`), all
//! row-major, little-endian, in the shard named by its [`SequenceMeta::shard`]:
//!
//! | field | shape | content |
//! |---|---|---|
//! | `x` | `[T, 15, 12]` | network input: per node 9 entries of `R_pᵀ R_k` (row-major) then `R_pᵀ (a_k − a_p)`, pelvis-sensor frame, m/s², unscaled; zeros on nodes without a sensor |
//! | `y` | `[T, 15, 9]` | network target: row-major `R_pelvisᵀ R_joint` of each node's joint |
//! | `imu_ori` | `[T, 6, 3, 3]` | sensor orientations (sensor → world), SMPL world axes, sensor order |
//! | `imu_acc` | `[T, 6, 3]` | sensor free accelerations, world frame, m/s² |
//! | `global` | `[T, 24, 3, 3]` | global joint rotations (joint rest frame → world) |
//! | `pelvis` | `[T, 3]` | pelvis joint position, world, metres |
//!
//! # Decisions
//! - A sequence is never split across shards. A shard is closed before a sequence that would
//!   take its tensors past the limit ([`DEFAULT_SHARD_BYTES`], 64 MiB); a sequence larger than
//!   the limit gets a shard of its own.
//! - Every file is written atomically ([`aagc_body::atomic::write_atomic_with`]): to
//!   `.<name>.<pid>.<random>.tmp` in the same directory (created new), fsynced, renamed over the final name, then the
//!   directory is fsynced. The manifest is written last, so a
//!   crashed run leaves no `manifest.json` and [`Dataset::open`] refuses the directory.
//! - [`DatasetWriter::create`] removes stale `shard-*.safetensors` and the temporary files of
//!   this format that a killed run left (their process no longer runs) (a directory without a manifest holds no dataset). With
//!   `overwrite` it first removes the old manifest, then those files.
//! - Sequence names are unique within a dataset (so [`Dataset::find`] is unambiguous); every
//!   sequence has the dataset's frame rate (default [`crate::TARGET_FPS`]); tensors must be
//!   finite. The writer refuses anything else.
//! - safetensors has no checksum: a flipped data byte is found only if it makes a value
//!   non-finite ([`Dataset::load`] checks finiteness); header damage, truncation, a missing
//!   tensor or a wrong dtype or shape are always found.
//! - [`Dataset::load`] reads only the sequence's own tensors (header, then the byte ranges),
//!   not the whole shard.

use crate::pipeline::gate::GateReport;
use crate::{DataError, Result};
use aagc_body::atomic::{write_atomic, write_atomic_with};
use aagc_body::fk::Pose;
use aagc_body::graph::NUM_NODES;
use aagc_body::imu::Imu;
use aagc_body::normalize::{INPUT_FEATURES, OUTPUT_FEATURES, network_input, network_target};
use aagc_body::sensors::NUM_SENSORS;
use aagc_body::skeleton::NUM_JOINTS;
use aagc_body::{Body, Mat3, Motion, Skeleton, Vec3};
use safetensors::tensor::{Dtype, Metadata, View};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The manifest's `format` value.
pub const FORMAT: &str = "aagc-dataset";
/// The manifest's `version` this module writes and reads.
pub const VERSION: u32 = 1;
/// The manifest's file name.
pub const MANIFEST: &str = "manifest.json";
/// Default shard size limit: 64 MiB of tensor data.
pub const DEFAULT_SHARD_BYTES: usize = 64 << 20;
/// Largest safetensors header [`Dataset::load`] accepts (bytes).
const MAX_HEADER_BYTES: u64 = 100 << 20;

/// The six tensors of a sequence, with their per-frame shapes (`[T, ..]` without `T`).
pub const FIELDS: [(&str, &[usize]); 6] = [
    ("x", &[NUM_NODES, INPUT_FEATURES]),
    ("y", &[NUM_NODES, OUTPUT_FEATURES]),
    ("imu_ori", &[NUM_SENSORS, 3, 3]),
    ("imu_acc", &[NUM_SENSORS, 3]),
    ("global", &[NUM_JOINTS, 3, 3]),
    ("pelvis", &[3]),
];

/// Floats per frame over all six tensors.
const FLOATS_PER_FRAME: usize = NUM_NODES * INPUT_FEATURES
    + NUM_NODES * OUTPUT_FEATURES
    + NUM_SENSORS * 9
    + NUM_SENSORS * 3
    + NUM_JOINTS * 9
    + 3;

/// The tensor name of field `field` of sequence `index`: `000012/x`.
pub fn tensor_name(index: usize, field: &str) -> String {
    format!("{index:06}/{field}")
}

/// The file name of shard `k` of a new dataset: `shard-00000.safetensors`.
pub fn shard_name(k: usize) -> String {
    generation_shard_name(0, k)
}

/// The file name of shard `k` of generation `g` (the number of times the folder's dataset was
/// overwritten): `shard-00000.safetensors` for 0, `shard-g1-00000.safetensors` after that.
fn generation_shard_name(g: u64, k: usize) -> String {
    if g == 0 {
        format!("shard-{k:05}.safetensors")
    } else {
        format!("shard-g{g}-{k:05}.safetensors")
    }
}

/// The generation of a shard file name, if it is one ([`generation_shard_name`]).
fn shard_generation(name: &str) -> Option<u64> {
    let inner = name.strip_prefix("shard-")?.strip_suffix(".safetensors")?;
    let (g, k) = match inner.strip_prefix('g') {
        Some(rest) => {
            let (g, k) = rest.split_once('-')?;
            (g.parse().ok()?, k)
        }
        None => (0, inner),
    };
    (!k.is_empty() && k.bytes().all(|b| b.is_ascii_digit())).then_some(g)
}

/// The prepared tensors of one sequence, flat row-major `f32` (see the module table).
///
/// # Shapes
/// `x: [T, 15, 12]`, `y: [T, 15, 9]`, `imu_ori: [T, 6, 3, 3]` (sensor → world), `imu_acc:
/// [T, 6, 3]` (world, m/s²), `global: [T, 24, 3, 3]` (joint → world), `pelvis: [T, 3]` (world,
/// m); SMPL world axes (+Y up).
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceData {
    /// Number of frames `T`.
    pub frames: usize,
    /// Network input `[T, 15, 12]`, pelvis-sensor frame, m/s².
    pub x: Vec<f32>,
    /// Network target `[T, 15, 9]`, pelvis frame.
    pub y: Vec<f32>,
    /// Sensor orientations `[T, 6, 3, 3]`, row-major, sensor → world.
    pub imu_ori: Vec<f32>,
    /// Sensor free accelerations `[T, 6, 3]`, world, m/s².
    pub imu_acc: Vec<f32>,
    /// Global joint rotations `[T, 24, 3, 3]`, row-major.
    pub global: Vec<f32>,
    /// Pelvis positions `[T, 3]`, world, metres.
    pub pelvis: Vec<f32>,
}

fn push_mat(out: &mut Vec<f32>, r: &Mat3) {
    for i in 0..3 {
        for j in 0..3 {
            out.push(r[(i, j)] as f32);
        }
    }
}

fn push_vec(out: &mut Vec<f32>, v: &Vec3) {
    out.extend(v.iter().map(|&x| x as f32));
}

fn mat_at(v: &[f32], k: usize) -> Mat3 {
    Mat3::from_fn(|i, j| f64::from(v[9 * k + 3 * i + j]))
}

impl SequenceData {
    /// The tensors of a motion and its IMU data (`x`, `y` from
    /// [`aagc_body::normalize::network_input`] and [`network_target`]).
    ///
    /// # Panics
    /// If `imu` and `motion` have different frame counts (the IMU data is made from the motion).
    pub fn from_motion(motion: &Motion, imu: &Imu) -> Self {
        let t = motion.frames();
        assert_eq!(imu.frames(), t, "IMU and motion frame counts differ");
        let mut imu_ori = Vec::with_capacity(t * NUM_SENSORS * 9);
        let mut imu_acc = Vec::with_capacity(t * NUM_SENSORS * 3);
        for (ori, acc) in imu.ori.iter().zip(&imu.acc) {
            ori.iter().for_each(|r| push_mat(&mut imu_ori, r));
            acc.iter().for_each(|a| push_vec(&mut imu_acc, a));
        }
        let mut global = Vec::with_capacity(t * NUM_JOINTS * 9);
        motion
            .global
            .iter()
            .for_each(|g| g.iter().for_each(|r| push_mat(&mut global, r)));
        let mut pelvis = Vec::with_capacity(t * 3);
        motion.pelvis.iter().for_each(|p| push_vec(&mut pelvis, p));
        SequenceData {
            frames: t,
            x: network_input(imu),
            y: network_target(motion),
            imu_ori,
            imu_acc,
            global,
            pelvis,
        }
    }

    /// The motion stored in `global` and `pelvis`, on `skeleton`, at [`crate::TARGET_FPS`]
    /// (the tensors do not carry a frame rate; [`Dataset::load_motion`] uses the manifest's).
    /// Rotations are the stored f32 values widened to f64 (orthonormal to ~1e-7).
    pub fn to_motion(&self, skeleton: Skeleton) -> Motion {
        let global: Vec<Pose> = (0..self.frames)
            .map(|t| std::array::from_fn(|j| mat_at(&self.global, t * NUM_JOINTS + j)))
            .collect();
        let pelvis = (0..self.frames)
            .map(|t| {
                Vec3::new(
                    f64::from(self.pelvis[3 * t]),
                    f64::from(self.pelvis[3 * t + 1]),
                    f64::from(self.pelvis[3 * t + 2]),
                )
            })
            .collect();
        Motion {
            fps: crate::TARGET_FPS,
            skeleton,
            pelvis,
            global,
        }
    }

    /// The sensor data stored in `imu_ori` and `imu_acc` (world frame, m/s²) at
    /// [`crate::TARGET_FPS`]: the f32 values widened to f64. `network_input` of it equals `x` to
    /// f32 rounding.
    pub fn to_imu(&self) -> Imu {
        let ori = (0..self.frames)
            .map(|t| std::array::from_fn(|k| mat_at(&self.imu_ori, t * NUM_SENSORS + k)))
            .collect();
        let acc = (0..self.frames)
            .map(|t| {
                std::array::from_fn(|k| {
                    let o = 3 * (t * NUM_SENSORS + k);
                    Vec3::new(
                        f64::from(self.imu_acc[o]),
                        f64::from(self.imu_acc[o + 1]),
                        f64::from(self.imu_acc[o + 2]),
                    )
                })
            })
            .collect();
        Imu {
            fps: crate::TARGET_FPS,
            ori,
            acc,
        }
    }

    /// The six fields in [`FIELDS`] order.
    fn fields(&self) -> [&[f32]; 6] {
        [
            &self.x,
            &self.y,
            &self.imu_ori,
            &self.imu_acc,
            &self.global,
            &self.pelvis,
        ]
    }

    /// Checks every field's length against `frames` and finiteness; the first problem found.
    fn check(&self) -> std::result::Result<(), String> {
        for ((name, shape), v) in FIELDS.iter().zip(self.fields()) {
            let want = self.frames * shape.iter().product::<usize>();
            if v.len() != want {
                return Err(format!(
                    "`{name}` has {} values, expected {want} for {} frames × {shape:?}",
                    v.len(),
                    self.frames
                ));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(format!("`{name}` value {i} is not finite"));
            }
        }
        Ok(())
    }
}

/// What the dataset records about one sequence (serde; one entry of `manifest.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SequenceMeta {
    /// Unique name within the dataset (e.g. the file stem).
    pub name: String,
    /// The input path as given to the preparer.
    pub source: String,
    /// Source format label, e.g. `bvh`, `asf/amc`, `amass-npz`, `procedural`.
    pub format: String,
    /// Frame rate of the source file, Hz.
    pub source_fps: f64,
    /// Frame rate of the stored tensors, Hz (the dataset's).
    pub fps: f64,
    /// Number of stored frames `T`.
    pub frames: usize,
    /// Duration, seconds (`frames / fps`).
    pub seconds: f64,
    /// The SMPL body the motion was put on.
    pub body: Body,
    /// RMS acceleration magnitude per sensor (sensor order), m/s².
    pub acc_rms: [f64; NUM_SENSORS],
    /// The shard file holding the tensors (file name only); filled by the writer.
    pub shard: String,
    /// Free-form notes, e.g. `unit detected: 0.0389 m`, `1 reference frame dropped`.
    pub notes: Vec<String>,
    /// The group of the committed real split (`cmu:02`, `aist:d04`, …;
    /// `datasets::splits::real_split`) for files of `../shared/data`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
    /// The key of that group's licence (`cmu`, `cc-by-4.0`, `mit`, `cc-by-nc-4.0`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub licence: Option<String>,
    /// What the data quality gate did (trimmed, repaired, split, low-pass cut-off;
    /// [`crate::pipeline::gate`]); absent for sequences that did not pass through it
    /// (measured IMU datasets, procedural motion, `--no-gate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gate: Option<GateReport>,
}

/// The dataset's `manifest.json` (serde, pretty JSON).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`FORMAT`] (`aagc-dataset`).
    pub format: String,
    /// Format version, [`VERSION`] (1).
    pub version: u32,
    /// Frame rate of every sequence, Hz.
    pub fps: f64,
    /// Tensor field name → shape, frame and unit text (the module table).
    pub layout: BTreeMap<String, String>,
    /// The sequences, in index order.
    pub sequences: Vec<SequenceMeta>,
    /// The shard file names, in order.
    pub shards: Vec<String>,
    /// The writer, e.g. `aagc-data 0.1.0`.
    pub created_by: String,
}

/// The `layout` text of the manifest.
pub fn layout() -> BTreeMap<String, String> {
    [
        (
            "x",
            "[T,15,12] f32: per graph node 9 entries of R_pelvis^T R_sensor (row-major) then 3 of \
             R_pelvis^T (a_sensor - a_pelvis); pelvis-sensor frame, m/s^2, unscaled; zeros on \
             nodes without a sensor",
        ),
        (
            "y",
            "[T,15,9] f32: per graph node R_pelvis^T R_joint (row-major); pelvis frame",
        ),
        (
            "imu_ori",
            "[T,6,3,3] f32: sensor orientation, sensor -> world, row-major; SMPL world (+Y up); \
             sensors l_forearm, r_forearm, l_shank, r_shank, head, pelvis",
        ),
        (
            "imu_acc",
            "[T,6,3] f32: sensor free acceleration (gravity removed), world frame, m/s^2",
        ),
        (
            "global",
            "[T,24,3,3] f32: SMPL global joint rotations, joint rest frame -> world, row-major",
        ),
        ("pelvis", "[T,3] f32: pelvis joint position, world, m"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect()
}

/// One tensor waiting to be written: shape and little-endian f32 bytes.
struct Pending {
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

impl View for &Pending {
    fn dtype(&self) -> Dtype {
        Dtype::F32
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

/// Writes a dataset directory: shards as sequences are added, the manifest on
/// [`finish`](Self::finish). Dropping it without `finish` leaves no manifest.
pub struct DatasetWriter {
    dir: PathBuf,
    shard_bytes: usize,
    fps: f64,
    pending: Vec<(String, Pending)>,
    pending_bytes: usize,
    shards: Vec<String>,
    sequences: Vec<SequenceMeta>,
    names: HashSet<String>,
    /// Generation of the shards this writer makes ([`generation_shard_name`]).
    generation: u64,
}

impl DatasetWriter {
    /// Creates `dir` (and parents) for a new dataset; refuses a directory that already holds a
    /// `manifest.json`.
    pub fn create(dir: &Path) -> Result<Self> {
        Self::create_with(dir, false)
    }

    /// As [`create`](Self::create); with `overwrite` an existing dataset in `dir` is replaced.
    ///
    /// The old dataset stays whole until the new manifest lands: the new shards get names of a
    /// new generation (`shard-g<N>-…`) beside the old ones, [`finish`](Self::finish) renames
    /// the new manifest over the old one and only then removes the old shards. A run killed at
    /// any moment leaves the old dataset or the new one, complete. Shard files that no
    /// manifest lists (a killed run's) and our temporary files of dead processes are removed
    /// here.
    pub fn create_with(dir: &Path, overwrite: bool) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
        let manifest = dir.join(MANIFEST);
        let mut keep: HashSet<String> = HashSet::new();
        let mut generation = 0;
        if manifest.exists() {
            if !overwrite {
                return Err(DataError::invalid(
                    &manifest,
                    "the directory already holds a dataset; choose another directory or \
                     overwrite it",
                ));
            }
            match Dataset::open(dir) {
                Ok(old) => {
                    keep = old.manifest.shards.iter().cloned().collect();
                    generation = keep
                        .iter()
                        .filter_map(|s| shard_generation(s))
                        .max()
                        .map_or(1, |g| g + 1);
                }
                // A broken dataset has nothing to keep.
                Err(_) => {
                    std::fs::remove_file(&manifest).map_err(|e| DataError::io(&manifest, e))?;
                    sync_dir(dir)?;
                }
            }
        }
        for entry in std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))? {
            let entry = entry.map_err(|e| DataError::io(dir, e))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if (is_shard_name(&name) && !keep.contains(&name)) || is_our_stale_tmp(&name) {
                let p = entry.path();
                std::fs::remove_file(&p).map_err(|e| DataError::io(&p, e))?;
            }
        }
        Ok(DatasetWriter {
            dir: dir.to_path_buf(),
            shard_bytes: DEFAULT_SHARD_BYTES,
            fps: crate::TARGET_FPS,
            pending: Vec::new(),
            pending_bytes: 0,
            shards: Vec::new(),
            sequences: Vec::new(),
            names: HashSet::new(),
            generation,
        })
    }

    /// Sets the shard size limit in bytes of tensor data (tests use a small one).
    pub fn with_shard_bytes(mut self, bytes: usize) -> Self {
        self.shard_bytes = bytes.max(1);
        self
    }

    /// Sets the dataset's frame rate (default [`crate::TARGET_FPS`]); every sequence must have it.
    pub fn with_fps(mut self, fps: f64) -> Self {
        self.fps = fps;
        self
    }

    /// Number of sequences added so far.
    pub fn len(&self) -> usize {
        self.sequences.len()
    }

    /// `true` before the first [`add`](Self::add).
    pub fn is_empty(&self) -> bool {
        self.sequences.is_empty()
    }

    /// Adds a sequence; `meta.shard` is filled in. Errors ([`DataError::Invalid`] naming the
    /// directory and the sequence): duplicate name, `meta.frames` ≠ `data.frames`, a field of
    /// the wrong length, a non-finite value, a frame rate other than the dataset's.
    pub fn add(&mut self, mut meta: SequenceMeta, data: &SequenceData) -> Result<()> {
        let bad =
            |msg: String| DataError::invalid(&self.dir, format!("sequence `{}`: {msg}", meta.name));
        if meta.name.is_empty() {
            return Err(bad("empty name".into()));
        }
        if self.names.contains(&meta.name) {
            return Err(bad(
                "a sequence of this name is already in the dataset".into()
            ));
        }
        if meta.frames != data.frames {
            return Err(bad(format!(
                "meta says {} frames, data has {}",
                meta.frames, data.frames
            )));
        }
        if (meta.fps - self.fps).abs() > 1e-9 * self.fps.abs().max(1.0) {
            return Err(bad(format!(
                "frame rate {} Hz, the dataset's is {} Hz",
                meta.fps, self.fps
            )));
        }
        data.check().map_err(bad)?;

        let bytes = data.frames * FLOATS_PER_FRAME * 4;
        if !self.pending.is_empty() && self.pending_bytes + bytes > self.shard_bytes {
            self.flush()?;
        }
        let index = self.sequences.len();
        for ((field, shape), v) in FIELDS.iter().zip(data.fields()) {
            let mut full = vec![data.frames];
            full.extend_from_slice(shape);
            let b: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            self.pending.push((
                tensor_name(index, field),
                Pending {
                    shape: full,
                    bytes: b,
                },
            ));
        }
        self.pending_bytes += bytes;
        meta.shard = generation_shard_name(self.generation, self.shards.len());
        self.names.insert(meta.name.clone());
        self.sequences.push(meta);
        Ok(())
    }

    /// Writes the open shard, if any.
    fn flush(&mut self) -> Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let name = generation_shard_name(self.generation, self.shards.len());
        let path = self.dir.join(&name);
        // One metadata entry: safetensors takes a HashMap, whose iteration order (and so the
        // header bytes) would differ between runs with two. Same seed, same bytes.
        let info: HashMap<String, String> =
            [("format".to_string(), format!("{FORMAT}/{VERSION}"))].into();
        let tensors: Vec<(&str, &Pending)> =
            self.pending.iter().map(|(n, p)| (n.as_str(), p)).collect();
        let bytes = safetensors::serialize(tensors, Some(info))
            .map_err(|e| DataError::invalid(&path, format!("writing safetensors: {e}")))?;
        write_atomic_with(&path, |f| f.write_all(&bytes))?;
        self.shards.push(name);
        self.pending.clear();
        self.pending_bytes = 0;
        Ok(())
    }

    /// Writes the last shard and then the manifest; returns the manifest.
    pub fn finish(mut self) -> Result<Manifest> {
        self.flush()?;
        let manifest = Manifest {
            format: FORMAT.to_string(),
            version: VERSION,
            fps: self.fps,
            layout: layout(),
            sequences: std::mem::take(&mut self.sequences),
            shards: std::mem::take(&mut self.shards),
            created_by: concat!("aagc-data ", env!("CARGO_PKG_VERSION")).to_string(),
        };
        let path = self.dir.join(MANIFEST);
        let json = serde_json::to_string_pretty(&manifest)
            .map_err(|e| DataError::invalid(&path, format!("serialising the manifest: {e}")))?;
        write_atomic(&path, json.as_bytes())?;
        // The new dataset is in place: the shards no manifest lists (the old generation's) go.
        let listed: HashSet<&String> = manifest.shards.iter().collect();
        for entry in std::fs::read_dir(&self.dir).map_err(|e| DataError::io(&self.dir, e))? {
            let entry = entry.map_err(|e| DataError::io(&self.dir, e))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if is_shard_name(&name) && !listed.contains(&name) {
                let p = entry.path();
                std::fs::remove_file(&p).map_err(|e| DataError::io(&p, e))?;
            }
        }
        sync_dir(&self.dir)?;
        Ok(manifest)
    }
}

fn is_shard_name(name: &str) -> bool {
    shard_generation(name).is_some()
}

/// A temporary file that a killed writer of this format left: `.<manifest or shard
/// name>.<pid>.<random>.tmp` ([`aagc_body::atomic::write_atomic_with`]) of a process that no
/// longer runs. Other tools' files, and those of a running writer, are not ours to remove.
fn is_our_stale_tmp(name: &str) -> bool {
    let Some(inner) = name.strip_prefix('.').and_then(|s| s.strip_suffix(".tmp")) else {
        return false;
    };
    let Some((base, _)) = inner
        .rsplit_once('.')
        .and_then(|(rest, _)| rest.rsplit_once('.'))
    else {
        return false;
    };
    (base == MANIFEST || is_shard_name(base))
        && aagc_body::atomic::temporary_owner(name, base)
            .is_some_and(|pid| !aagc_body::atomic::process_is_running(pid))
}

/// Fsyncs a directory so a rename in it is durable (a no-op where directories cannot be opened).
fn sync_dir(dir: &Path) -> Result<()> {
    #[cfg(unix)]
    {
        let d = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        File::open(d)
            .and_then(|f| f.sync_all())
            .map_err(|e| DataError::io(d, e))?;
    }
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// A dataset directory opened for reading.
#[derive(Clone, Debug)]
pub struct Dataset {
    dir: PathBuf,
    manifest: Manifest,
    by_name: HashMap<String, usize>,
}

impl Dataset {
    /// Opens a dataset: reads `manifest.json` and checks its format, version, that every shard
    /// it lists exists, that each sequence's shard is listed and that names are unique.
    pub fn open(dir: &Path) -> Result<Self> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| DataError::io(&path, e))?;
        let manifest: Manifest = serde_json::from_str(&text).map_err(|e| DataError::Parse {
            path: path.clone(),
            line: e.line(),
            msg: format!("not a dataset manifest: {e}"),
        })?;
        let key = |key: String, msg: String| DataError::Key {
            path: path.clone(),
            key,
            msg,
        };
        if manifest.format != FORMAT {
            return Err(key(
                "format".into(),
                format!("`{}`, expected `{FORMAT}`", manifest.format),
            ));
        }
        if manifest.version != VERSION {
            return Err(key(
                "version".into(),
                format!(
                    "{}, this reader understands version {VERSION}",
                    manifest.version
                ),
            ));
        }
        for s in &manifest.shards {
            if s.contains(['/', '\\']) || s.starts_with('.') {
                return Err(key(
                    "shards".into(),
                    format!("`{s}` is not a plain file name"),
                ));
            }
            let p = dir.join(s);
            if !p.is_file() {
                return Err(DataError::invalid(
                    &p,
                    format!("shard listed in {} is missing", path.display()),
                ));
            }
        }
        let mut by_name = HashMap::new();
        for (i, m) in manifest.sequences.iter().enumerate() {
            if !manifest.shards.contains(&m.shard) {
                return Err(key(
                    format!("sequences[{i}].shard"),
                    format!("`{}` is not in `shards`", m.shard),
                ));
            }
            if by_name.insert(m.name.clone(), i).is_some() {
                return Err(key(
                    format!("sequences[{i}].name"),
                    format!("`{}` occurs twice", m.name),
                ));
            }
        }
        Ok(Dataset {
            dir: dir.to_path_buf(),
            manifest,
            by_name,
        })
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The dataset directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Number of sequences.
    pub fn len(&self) -> usize {
        self.manifest.sequences.len()
    }

    /// `true` when the dataset holds no sequence.
    pub fn is_empty(&self) -> bool {
        self.manifest.sequences.is_empty()
    }

    /// The index of the sequence named `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.by_name.get(name).copied()
    }

    /// Reads sequence `index`'s tensors from its shard and checks dtype (F32), shapes
    /// (`[frames, ..]` per the module table) and finiteness. Errors name the shard file and
    /// the tensor ([`DataError::Key`]); a damaged or truncated shard is [`DataError::Invalid`].
    pub fn load(&self, index: usize) -> Result<SequenceData> {
        let meta = self
            .manifest
            .sequences
            .get(index)
            .ok_or_else(|| DataError::Key {
                path: self.dir.join(MANIFEST),
                key: format!("sequences[{index}]"),
                msg: format!("out of range: the dataset has {} sequences", self.len()),
            })?;
        let path = self.dir.join(&meta.shard);
        let mut shard = ShardReader::open(&path)?;
        let mut out: Vec<Vec<f32>> = Vec::with_capacity(FIELDS.len());
        for (field, shape) in FIELDS {
            let mut want = vec![meta.frames];
            want.extend_from_slice(shape);
            out.push(shard.read_f32(&tensor_name(index, field), &want)?);
        }
        let mut it = out.into_iter();
        let mut next = || it.next().unwrap_or_default();
        Ok(SequenceData {
            frames: meta.frames,
            x: next(),
            y: next(),
            imu_ori: next(),
            imu_acc: next(),
            global: next(),
            pelvis: next(),
        })
    }

    /// Sequence `index` as a motion on its body's skeleton at the dataset's frame rate.
    pub fn load_motion(&self, index: usize) -> Result<Motion> {
        let data = self.load(index)?;
        let mut m = data.to_motion(Skeleton::smpl(self.manifest.sequences[index].body));
        m.fps = self.manifest.fps;
        Ok(m)
    }
}

/// A safetensors file opened for reading individual tensors: the header is parsed and checked
/// against the file size; tensor bytes are read on demand.
struct ShardReader {
    path: PathBuf,
    file: File,
    data_start: u64,
    meta: Metadata,
}

impl ShardReader {
    fn open(path: &Path) -> Result<Self> {
        let io = |e| DataError::io(path, e);
        let mut file = File::open(path).map_err(io)?;
        let size = file.metadata().map_err(io)?.len();
        let invalid = |msg: String| DataError::invalid(path, format!("not a valid shard: {msg}"));
        let mut n8 = [0u8; 8];
        file.read_exact(&mut n8).map_err(|_| {
            invalid(format!(
                "{size} bytes, shorter than the 8-byte header length"
            ))
        })?;
        let n = u64::from_le_bytes(n8);
        if n > MAX_HEADER_BYTES || n + 8 > size {
            return Err(invalid(format!(
                "header length {n} does not fit a {size}-byte file"
            )));
        }
        let mut header = vec![0u8; n as usize];
        file.read_exact(&mut header).map_err(io)?;
        let meta: Metadata = serde_json::from_slice(&header)
            .map_err(|e| invalid(format!("bad safetensors header: {e}")))?;
        let data_len = meta.data_len() as u64;
        if 8 + n + data_len != size {
            return Err(invalid(format!(
                "header describes {} bytes, the file has {size} (truncated or padded)",
                8 + n + data_len
            )));
        }
        Ok(ShardReader {
            path: path.to_path_buf(),
            file,
            data_start: 8 + n,
            meta,
        })
    }

    /// Reads tensor `name`, which must be F32 of shape `shape`, and checks finiteness.
    fn read_f32(&mut self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let key_err = |msg: String| DataError::Key {
            path: self.path.clone(),
            key: name.to_string(),
            msg,
        };
        let info = self
            .meta
            .info(name)
            .ok_or_else(|| key_err("tensor missing from the shard".into()))?;
        if info.dtype != Dtype::F32 {
            return Err(key_err(format!("dtype {:?}, expected F32", info.dtype)));
        }
        if info.shape != shape {
            return Err(key_err(format!(
                "shape {:?}, expected {shape:?}",
                info.shape
            )));
        }
        let (s, e) = info.data_offsets;
        let mut bytes = vec![0u8; e - s];
        self.file
            .seek(SeekFrom::Start(self.data_start + s as u64))
            .and_then(|_| self.file.read_exact(&mut bytes))
            .map_err(|e| DataError::io(&self.path, e))?;
        let v: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(key_err(format!("value {i} is not finite (damaged data)")));
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::fk::local_to_global;
    use aagc_body::imu::{DEFAULT_SMOOTHING, synthesize};
    use aagc_body::rotation::axis_angle_to_matrix;

    /// Stored f32 vs the f64 source: relative precision of f32 on values of order 1–10.
    const F32_TOL: f64 = 1e-5;

    /// A smooth test motion: each joint swings about its own axis, the pelvis walks forward.
    fn motion(frames: usize, phase: f64) -> Motion {
        let s = Skeleton::smpl(Body::Female);
        let local: Vec<Pose> = (0..frames)
            .map(|t| {
                let tt = t as f64 / 60.0;
                std::array::from_fn(|j| {
                    let a = 0.4 * (2.0 * tt + phase + j as f64).sin();
                    axis_angle_to_matrix(Vec3::new(a, 0.5 * a, -0.3 * a))
                })
            })
            .collect();
        let pelvis = (0..frames)
            .map(|t| Vec3::new(0.0, 0.9, 0.01 * t as f64 + phase))
            .collect();
        Motion {
            fps: 60.0,
            skeleton: s,
            pelvis,
            global: local.iter().map(local_to_global).collect(),
        }
    }

    fn meta(name: &str, m: &Motion, imu: &Imu) -> SequenceMeta {
        SequenceMeta {
            name: name.into(),
            source: format!("generated/{name}"),
            format: "test".into(),
            source_fps: 120.0,
            fps: m.fps,
            frames: m.frames(),
            seconds: m.seconds(),
            body: Body::Female,
            acc_rms: imu.acc_rms(),
            shard: String::new(),
            notes: vec!["made by a test".into()],
            group: None,
            licence: None,
            gate: None,
        }
    }

    /// Writes `lens.len()` sequences with a shard limit of `shard_bytes`.
    fn write(dir: &Path, lens: &[usize], shard_bytes: usize) -> (Manifest, Vec<SequenceData>) {
        let mut w = DatasetWriter::create(dir)
            .unwrap()
            .with_shard_bytes(shard_bytes);
        let mut datas = Vec::new();
        for (i, &n) in lens.iter().enumerate() {
            let m = motion(n, i as f64);
            let imu = synthesize(&m, DEFAULT_SMOOTHING);
            let d = SequenceData::from_motion(&m, &imu);
            w.add(meta(&format!("seq{i}"), &m, &imu), &d).unwrap();
            datas.push(d);
        }
        (w.finish().unwrap(), datas)
    }

    /// Overwriting keeps the old dataset whole until the new manifest lands; a writer dropped
    /// half-way (a killed run) leaves the old one, whose next overwrite clears the orphans.
    #[test]
    fn overwrite_replaces_a_dataset_only_when_the_new_one_is_complete() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), &[20, 20], 20 * FLOATS_PER_FRAME * 4);
        assert_eq!(
            files(dir.path()),
            [MANIFEST, &shard_name(0), &shard_name(1)]
        );
        let add = |w: &mut DatasetWriter, name: &str, n: usize| {
            let m = motion(n, 1.0);
            let imu = synthesize(&m, DEFAULT_SMOOTHING);
            w.add(meta(name, &m, &imu), &SequenceData::from_motion(&m, &imu))
                .unwrap();
        };
        // Killed: the new generation's first shard is written, then the writer is dropped.
        {
            let mut w = DatasetWriter::create_with(dir.path(), true)
                .unwrap()
                .with_shard_bytes(10 * FLOATS_PER_FRAME * 4);
            add(&mut w, "new0", 10);
            add(&mut w, "new1", 10);
        }
        assert!(files(dir.path()).contains(&"shard-g1-00000.safetensors".to_string()));
        let old = Dataset::open(dir.path()).unwrap();
        assert_eq!(old.len(), 2);
        for i in 0..2 {
            old.load(i).unwrap();
        }
        // The rerun clears the orphan and replaces the old dataset when it finishes.
        let mut w = DatasetWriter::create_with(dir.path(), true).unwrap();
        assert_eq!(
            files(dir.path()),
            [MANIFEST, &shard_name(0), &shard_name(1)]
        );
        add(&mut w, "new", 12);
        let man = w.finish().unwrap();
        assert_eq!(man.shards, ["shard-g1-00000.safetensors"]);
        assert_eq!(files(dir.path()), [MANIFEST, "shard-g1-00000.safetensors"]);
        let ds = Dataset::open(dir.path()).unwrap();
        assert_eq!((ds.len(), ds.load(0).unwrap().frames), (1, 12));
        // The next generation is 2.
        let mut w = DatasetWriter::create_with(dir.path(), true).unwrap();
        add(&mut w, "newer", 12);
        assert_eq!(w.finish().unwrap().shards, ["shard-g2-00000.safetensors"]);
        for (name, g) in [
            ("shard-00000.safetensors", Some(0)),
            ("shard-g12-00003.safetensors", Some(12)),
            ("shard-g-00003.safetensors", None),
            ("shard-gx-00003.safetensors", None),
            ("shard-.safetensors", None),
            ("shard-g1-.safetensors", None),
        ] {
            assert_eq!(shard_generation(name), g, "{name}");
        }
    }

    fn files(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    /// JSON float parsing in serde_json (without its `float_roundtrip` feature) may be off by
    /// an ulp; everything else must be equal.
    const JSON_F64_REL_TOL: f64 = 1e-15;

    fn assert_same_manifest(a: &Manifest, b: &Manifest) {
        let close = |x: f64, y: f64| (x - y).abs() <= JSON_F64_REL_TOL * x.abs().max(y.abs());
        assert!(close(a.fps, b.fps));
        assert_eq!(a.sequences.len(), b.sequences.len());
        for (s, t) in a.sequences.iter().zip(&b.sequences) {
            assert!(close(s.source_fps, t.source_fps) && close(s.fps, t.fps));
            assert!(close(s.seconds, t.seconds));
            for k in 0..NUM_SENSORS {
                assert!(
                    close(s.acc_rms[k], t.acc_rms[k]),
                    "{} vs {}",
                    s.acc_rms[k],
                    t.acc_rms[k]
                );
            }
            let strip = |m: &SequenceMeta| SequenceMeta {
                source_fps: 0.0,
                fps: 0.0,
                seconds: 0.0,
                acc_rms: [0.0; NUM_SENSORS],
                ..m.clone()
            };
            assert_eq!(strip(s), strip(t));
        }
        let strip = |m: &Manifest| Manifest {
            fps: 0.0,
            sequences: Vec::new(),
            ..m.clone()
        };
        assert_eq!(strip(a), strip(b));
    }

    #[test]
    fn round_trip_across_shards() {
        let dir = tempfile::tempdir().unwrap();
        let per_frame = FLOATS_PER_FRAME * 4;
        // Limit of 100 frames: 60+30 share shard 0; 80 opens shard 1; 150 (over the limit)
        // gets shard 2 alone; 10 opens shard 3.
        let lens = [60, 30, 80, 150, 10];
        let (manifest, datas) = write(dir.path(), &lens, 100 * per_frame);
        let shards: Vec<&str> = manifest
            .sequences
            .iter()
            .map(|m| m.shard.as_str())
            .collect();
        assert_eq!(
            shards,
            [
                "shard-00000.safetensors",
                "shard-00000.safetensors",
                "shard-00001.safetensors",
                "shard-00002.safetensors",
                "shard-00003.safetensors"
            ]
        );
        assert_eq!(manifest.shards.len(), 4);
        assert_eq!(
            files(dir.path()),
            [
                "manifest.json",
                "shard-00000.safetensors",
                "shard-00001.safetensors",
                "shard-00002.safetensors",
                "shard-00003.safetensors"
            ],
            "no temp files left"
        );
        // Each shard holds exactly its sequences' tensors, with the documented names.
        let bytes = std::fs::read(dir.path().join("shard-00000.safetensors")).unwrap();
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let mut names = st.names();
        names.sort();
        assert_eq!(names.len(), 12);
        assert_eq!(names[0], "000000/global");
        assert_eq!(st.tensor("000001/x").unwrap().shape(), &[30, 15, 12]);

        let ds = Dataset::open(dir.path()).unwrap();
        assert_same_manifest(ds.manifest(), &manifest);
        assert_eq!(ds.len(), 5);
        assert_eq!(ds.manifest().format, "aagc-dataset");
        assert_eq!(ds.manifest().version, 1);
        for (i, d) in datas.iter().enumerate() {
            assert_eq!(&ds.load(i).unwrap(), d, "sequence {i} bit-exact");
            assert_eq!(ds.find(&format!("seq{i}")), Some(i));
        }
        assert_eq!(ds.find("nope"), None);
        assert!(matches!(ds.load(5), Err(DataError::Key { .. })));

        // The motion comes back: joint positions match the f64 source to f32 precision.
        let m = ds.load_motion(2).unwrap();
        let src = motion(80, 2.0);
        assert_eq!(m.fps, 60.0);
        for (a, b) in m.joint_positions().iter().zip(src.joint_positions()) {
            for j in 0..NUM_JOINTS {
                assert!((a[j] - b[j]).amax() < F32_TOL);
            }
        }
        assert!(m.validate().is_ok());
        // x and y are the body crate's tensors of that motion.
        let imu = synthesize(&src, DEFAULT_SMOOTHING);
        assert_eq!(ds.load(2).unwrap().x, network_input(&imu));
        assert_eq!(ds.load(2).unwrap().y, network_target(&src));
    }

    #[test]
    fn manifest_json_is_pretty_and_names_the_layout() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), &[20], DEFAULT_SHARD_BYTES);
        let text = std::fs::read_to_string(dir.path().join(MANIFEST)).unwrap();
        assert!(text.contains("\n  \"format\": \"aagc-dataset\""));
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["version"], 1);
        assert_eq!(v["sequences"][0]["body"], "female");
        assert_eq!(v["sequences"][0]["shard"], "shard-00000.safetensors");
        for (f, _) in FIELDS {
            assert!(v["layout"][f].as_str().unwrap().starts_with('['), "{f}");
        }
    }

    #[test]
    fn writer_refuses_bad_sequences_and_existing_datasets() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), &[20], DEFAULT_SHARD_BYTES);
        assert!(matches!(
            DatasetWriter::create(dir.path()),
            Err(DataError::Invalid { .. })
        ));
        let mut w = DatasetWriter::create_with(dir.path(), true).unwrap();
        // Until the new manifest lands, the old dataset is whole.
        assert_eq!(
            Dataset::open(dir.path()).unwrap().len(),
            1,
            "old dataset kept"
        );
        let m = motion(10, 0.0);
        let imu = synthesize(&m, DEFAULT_SMOOTHING);
        let d = SequenceData::from_motion(&m, &imu);
        w.add(meta("a", &m, &imu), &d).unwrap();
        let mut wrong_frames = meta("b", &m, &imu);
        wrong_frames.frames = 9;
        let mut wrong_fps = meta("c", &m, &imu);
        wrong_fps.fps = 30.0;
        let mut short = d.clone();
        short.y.pop();
        let mut nan = d.clone();
        nan.imu_acc[5] = f32::NAN;
        for (what, mt, data) in [
            ("duplicate name", meta("a", &m, &imu), &d),
            ("frames mismatch", wrong_frames, &d),
            ("fps mismatch", wrong_fps, &d),
            ("short field", meta("d", &m, &imu), &short),
            ("non-finite", meta("e", &m, &imu), &nan),
        ] {
            let err = w.add(mt, data).unwrap_err();
            assert!(matches!(err, DataError::Invalid { .. }), "{what}: {err}");
            eprintln!("{what}: {err}");
        }
        assert_eq!(w.len(), 1);
        let man = w.finish().unwrap();
        assert_eq!(man.sequences.len(), 1);
    }

    /// A writer dropped before `finish` leaves no manifest (and so no openable dataset), and
    /// the next `create` clears its shards.
    #[test]
    fn crashed_run_leaves_no_manifest() {
        let dir = tempfile::tempdir().unwrap();
        let per_frame = FLOATS_PER_FRAME * 4;
        {
            let mut w = DatasetWriter::create(dir.path())
                .unwrap()
                .with_shard_bytes(10 * per_frame);
            for i in 0..3 {
                let m = motion(10, i as f64);
                let imu = synthesize(&m, DEFAULT_SMOOTHING);
                w.add(
                    meta(&format!("s{i}"), &m, &imu),
                    &SequenceData::from_motion(&m, &imu),
                )
                .unwrap();
            }
        }
        let left = files(dir.path());
        assert_eq!(left, [shard_name(0), shard_name(1)], "shards only, no tmp");
        assert!(matches!(
            Dataset::open(dir.path()),
            Err(DataError::Io { .. })
        ));
        // A killed writer's temporary (its pid above pid_max cannot run) is removed; a running
        // writer's and other tools' temporary files are not ours to remove.
        std::fs::write(
            dir.path()
                .join(".shard-00007.safetensors.4194999999.a1b2c3.tmp"),
            b"x",
        )
        .unwrap();
        let keep = [
            ".shard-00007.safetensors.1.a1b2c3.tmp",
            ".notes.txt.tmp",
            ".manifest.json.tmp",
        ];
        for k in keep {
            std::fs::write(dir.path().join(k), b"theirs").unwrap();
        }
        let w = DatasetWriter::create(dir.path()).unwrap();
        let mut want: Vec<String> = keep.iter().map(|k| k.to_string()).collect();
        want.sort();
        assert_eq!(files(dir.path()), want);
        for k in keep {
            std::fs::remove_file(dir.path().join(k)).unwrap();
        }
        let man = w.finish().unwrap();
        assert!(man.sequences.is_empty() && man.shards.is_empty());
        assert!(Dataset::open(dir.path()).unwrap().is_empty());
    }

    /// Replaces shard 0 of a one-sequence dataset with `tensors`.
    fn rewrite_shard(dir: &Path, tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)>) {
        let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = tensors
            .iter()
            .map(|(n, dt, s, b)| {
                (
                    n.clone(),
                    safetensors::tensor::TensorView::new(*dt, s.clone(), b).unwrap(),
                )
            })
            .collect();
        let bytes = safetensors::serialize(views, None).unwrap();
        std::fs::write(dir.join(shard_name(0)), bytes).unwrap();
    }

    fn tensors_of(d: &SequenceData) -> Vec<(String, Dtype, Vec<usize>, Vec<u8>)> {
        FIELDS
            .iter()
            .zip(d.fields())
            .map(|((f, shape), v)| {
                let mut s = vec![d.frames];
                s.extend_from_slice(shape);
                (
                    tensor_name(0, f),
                    Dtype::F32,
                    s,
                    v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                )
            })
            .collect()
    }

    #[test]
    fn damaged_shards_give_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let (_, datas) = write(dir.path(), &[12], DEFAULT_SHARD_BYTES);
        let shard = dir.path().join(shard_name(0));
        let good = std::fs::read(&shard).unwrap();
        let d = &datas[0];

        // Control: the rewrite helper itself yields a loadable shard.
        rewrite_shard(dir.path(), tensors_of(d));
        assert_eq!(&Dataset::open(dir.path()).unwrap().load(0).unwrap(), d);

        enum Want {
            Invalid,
            Key(&'static str),
        }
        type Damage = Box<dyn Fn()>;
        let mut cases: Vec<(&str, Damage, Want)> = Vec::new();
        let (g, s) = (good.clone(), shard.clone());
        cases.push((
            "truncated",
            Box::new(move || std::fs::write(&s, &g[..g.len() - 100]).unwrap()),
            Want::Invalid,
        ));
        let (g, s) = (good.clone(), shard.clone());
        cases.push((
            "header bytes overwritten",
            Box::new(move || {
                let mut b = g.clone();
                b[8..40].fill(b'#');
                std::fs::write(&s, b).unwrap()
            }),
            Want::Invalid,
        ));
        let s = shard.clone();
        cases.push((
            "not safetensors at all",
            Box::new(move || std::fs::write(&s, b"hello").unwrap()),
            Want::Invalid,
        ));
        let (dd, p) = (d.clone(), dir.path().to_path_buf());
        cases.push((
            "missing tensor",
            Box::new(move || {
                let mut t = tensors_of(&dd);
                t.retain(|(n, ..)| n != "000000/y");
                rewrite_shard(&p, t)
            }),
            Want::Key("000000/y"),
        ));
        let (dd, p) = (d.clone(), dir.path().to_path_buf());
        cases.push((
            "wrong shape",
            Box::new(move || {
                let mut t = tensors_of(&dd);
                t[0].2 = vec![12, 15, 6, 2]; // x, same byte count
                rewrite_shard(&p, t)
            }),
            Want::Key("000000/x"),
        ));
        let (dd, p) = (d.clone(), dir.path().to_path_buf());
        cases.push((
            "wrong frame count",
            Box::new(move || {
                let mut t = tensors_of(&dd);
                t[5].2 = vec![6, 6]; // pelvis [12,3] stored as [6,6]
                rewrite_shard(&p, t)
            }),
            Want::Key("000000/pelvis"),
        ));
        let (dd, p) = (d.clone(), dir.path().to_path_buf());
        cases.push((
            "wrong dtype",
            Box::new(move || {
                let mut t = tensors_of(&dd);
                t[2].1 = Dtype::I32;
                rewrite_shard(&p, t)
            }),
            Want::Key("000000/imu_ori"),
        ));
        let (dd, p) = (d.clone(), dir.path().to_path_buf());
        cases.push((
            "NaN in data",
            Box::new(move || {
                let mut t = tensors_of(&dd);
                t[4].3[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
                rewrite_shard(&p, t)
            }),
            Want::Key("000000/global"),
        ));
        for (what, damage, want) in cases {
            damage();
            let ds = Dataset::open(dir.path()).unwrap();
            let err = ds.load(0).unwrap_err();
            let ok = match (&want, &err) {
                (Want::Invalid, DataError::Invalid { path, .. }) => path == &shard,
                (Want::Key(k), DataError::Key { path, key, .. }) => path == &shard && key == k,
                _ => false,
            };
            assert!(ok, "{what}: unexpected {err}");
            eprintln!("{what}: {err}");
        }
    }

    #[test]
    fn bad_manifests_give_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), &[12], DEFAULT_SHARD_BYTES);
        let mpath = dir.path().join(MANIFEST);
        let good = std::fs::read_to_string(&mpath).unwrap();
        let v: serde_json::Value = serde_json::from_str(&good).unwrap();
        let edit = |f: &dyn Fn(&mut serde_json::Value)| {
            let mut w = v.clone();
            f(&mut w);
            serde_json::to_string_pretty(&w).unwrap()
        };
        let cases: Vec<(&str, String, &str)> = vec![
            (
                "not JSON",
                "{ \"format\": \"aagc-dataset\",\n oops".into(),
                "parse",
            ),
            (
                "missing field",
                edit(&|w| {
                    w.as_object_mut().unwrap().remove("shards");
                }),
                "parse",
            ),
            (
                "wrong format",
                edit(&|w| w["format"] = "other".into()),
                "format",
            ),
            (
                "wrong version",
                edit(&|w| w["version"] = 2.into()),
                "version",
            ),
            (
                "shard not listed",
                edit(&|w| w["sequences"][0]["shard"] = "shard-00009.safetensors".into()),
                "sequences[0].shard",
            ),
            (
                "shard path escapes",
                edit(&|w| w["shards"][0] = "../x.safetensors".into()),
                "shards",
            ),
            (
                "listed shard missing",
                edit(&|w| {
                    w["shards"]
                        .as_array_mut()
                        .unwrap()
                        .push("shard-00001.safetensors".into())
                }),
                "missing",
            ),
        ];
        for (what, text, want) in cases {
            std::fs::write(&mpath, text).unwrap();
            let err = Dataset::open(dir.path()).unwrap_err();
            let ok = match (&err, want) {
                (DataError::Parse { path, .. }, "parse") => path == &mpath,
                (DataError::Invalid { path, .. }, "missing") => {
                    path == &dir.path().join("shard-00001.safetensors")
                }
                (DataError::Key { path, key, .. }, k) => path == &mpath && key == k,
                _ => false,
            };
            assert!(ok, "{what}: unexpected {err}");
            eprintln!("{what}: {err}");
        }
        std::fs::write(&mpath, good).unwrap();
        assert_eq!(Dataset::open(dir.path()).unwrap().len(), 1);
    }
}
