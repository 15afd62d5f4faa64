//! The SMPL body model file: shape (`betas`) → skeleton, and linear blend skinning (LBS) of the
//! mesh, so that virtual sensors sit on real mesh vertices (TransPose's vertex ids
//! [`TRANSPOSE_VERTEX_IDS`]) and the skeleton follows the subject's shape.
//!
//! # Files
//! Both forms of the model are read, with the same keys and shapes (V = 6890 vertices for SMPL,
//! B shape components, 10 in the 1.0.0 models, up to 300 in later ones):
//!
//! | key | shape | content |
//! |---|---|---|
//! | `v_template` | `[V, 3]` | mean-shape rest vertices, model axes, metres |
//! | `shapedirs` | `[V, 3, B]` | shape blend shapes (metres per unit beta) |
//! | `posedirs` | `[V, 3, 207]` | pose blend shapes, over `(R_j − I)` of joints 1..24, row-major |
//! | `J_regressor` | `[24, V]` | joint regressor (dense in `.npz`; a `scipy.sparse` matrix in `.pkl`) |
//! | `weights` | `[V, 24]` | skinning weights (rows sum to 1) |
//! | `kintree_table` | `[2, 24]` | row 0: parents (root: −1 or 2³²−1), row 1: joint ids |
//! | `f` | `[F, 3]` | triangles (vertex indices) |
//!
//! - `.npz`: as `numpy.savez` writes the model's arrays (stored or compressed; any float dtype).
//! - `.pkl`: the original SMPL 1.0.0 / 1.1.0 pickle, read with the safe reader
//!   ([`super::pickle`], nothing executed). Its `J_regressor` is a `scipy.sparse` CSC (or CSR)
//!   matrix and some arrays are `chumpy` objects; the reader accepts exactly these classes as
//!   inert records (`scipy.sparse.csc.csc_matrix`, `scipy.sparse._csc.csc_matrix`, the `csr`
//!   equivalents, `chumpy.*`), takes the sparse matrix from its `data`, `indices`, `indptr` and
//!   `_shape` state and a chumpy array from its `x` state. Anything else in the file is refused
//!   with the error naming the global; convert such a file to `.npz` once (docs/datasets.md).
//!
//! # Model
//! For shape `β` (the first `min(B, len β)` values are used; missing ones are 0):
//! `v_shaped = v_template + shapedirs · β`, rest joints `J = J_regressor · v_shaped`. For a frame
//! with global joint rotations `G_j`, local rotations `L_j` and joint world positions `p_j` (FK
//! on `J` from the pelvis), `v_posed = v_shaped + posedirs · vec(L_j − I, j = 1..23)` and
//! `v = Σ_j w_vj (G_j (v_posed − J_j) + p_j)` (SMPL's LBS, written with world joint positions:
//! `p_j = pelvis + Σ G_parent · (J_j − J_parent)`; in SMPL terms the pelvis is `trans + J_0`).
//!
//! # Decisions
//! - The sensor positions are the LBS positions of [`TRANSPOSE_VERTEX_IDS`] (TransPose
//!   `preprocess.py`), their orientations the global rotations of the sensor joints, their
//!   accelerations the second difference of the vertex track ([`aagc_body::imu::acceleration`],
//!   same smoothing as the skeleton path). Pose blend shapes move the vertices (TransPose uses
//!   the full SMPL forward pass too).
//! - [`SmplModel::skeleton`] gives the shaped rest joints and, as sensor offsets, each sensor
//!   vertex minus its joint in the rest pose, so the skeleton-offset path
//!   ([`aagc_body::imu::synthesize`]) on that skeleton equals the mesh path in the rest pose and
//!   for rigidly skinned sensor vertices.
//! - `kintree_table` must give the SMPL tree ([`aagc_body::skeleton::PARENTS`]); skinning
//!   weights must be ≥ 0 and sum to 1 within [`WEIGHT_SUM_TOL`]; all values finite.

use crate::formats::npz::Npz;
use crate::formats::pickle::{self, NdArray, PyValue};
use crate::{DataError, Result};
use aagc_body::fk::{self, Pose, identity_pose};
use aagc_body::imu::{self, Imu};
use aagc_body::sensors::{NUM_SENSORS, SENSOR_JOINTS};
use aagc_body::skeleton::{NUM_JOINTS, PARENTS};
use aagc_body::{Mat3, Motion, Skeleton, Vec3};
use std::path::{Path, PathBuf};

/// The SMPL vertices TransPose puts its six sensors on, in sensor order (left forearm, right
/// forearm, left shank, right shank, head, pelvis).
pub const TRANSPOSE_VERTEX_IDS: [usize; NUM_SENSORS] = [1961, 5424, 1176, 4662, 411, 3021];
/// Pose blend-shape features: `(R_j − I)` of joints 1..24, 9 values each.
pub const POSE_FEATURES: usize = 9 * (NUM_JOINTS - 1);
/// Tolerance on the sum of a vertex's skinning weights.
pub const WEIGHT_SUM_TOL: f64 = 1e-4;

/// Classes of the original SMPL pickle that are read as inert records.
const PKL_CLASSES: [&str; 5] = [
    "scipy.sparse.csc.csc_matrix",
    "scipy.sparse._csc.csc_matrix",
    "scipy.sparse.csr.csr_matrix",
    "scipy.sparse._csr.csr_matrix",
    "chumpy.*",
];

/// An SMPL body model (see the module doc for keys, shapes and formulas).
#[derive(Clone, PartialEq)]
pub struct SmplModel {
    /// The file it came from.
    pub source: PathBuf,
    /// Mean-shape rest vertices `[V]`, model axes, metres.
    pub v_template: Vec<Vec3>,
    /// Shape components B.
    pub num_betas: usize,
    /// Shape blend shapes `[V, 3, B]`, flat row-major.
    pub shapedirs: Vec<f64>,
    /// Pose blend shapes `[V, 3, 207]`, flat row-major.
    pub posedirs: Vec<f64>,
    /// Joint regressor, per joint the `(vertex, weight)` pairs with non-zero weight.
    pub j_regressor: Vec<Vec<(usize, f64)>>,
    /// Skinning weights `[V][24]`.
    pub weights: Vec<[f64; NUM_JOINTS]>,
    /// Triangles `[F]`.
    pub faces: Vec<[u32; 3]>,
    /// The vertices carrying the six sensors, in sensor order (default
    /// [`TRANSPOSE_VERTEX_IDS`]).
    pub sensor_vertices: [usize; NUM_SENSORS],
}

impl std::fmt::Debug for SmplModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SmplModel")
            .field("source", &self.source)
            .field("vertices", &self.v_template.len())
            .field("num_betas", &self.num_betas)
            .field("faces", &self.faces.len())
            .field("sensor_vertices", &self.sensor_vertices)
            .finish()
    }
}

/// Reads one model array by key.
type SourceFn = dyn FnMut(&str) -> Result<Source>;

/// One model array as read: dense, or sparse `(rows, cols, triplets)`.
enum Source {
    Dense(Vec<usize>, Vec<f64>),
    Sparse(usize, usize, Vec<(usize, usize, f64)>),
}

impl Source {
    fn shape(&self) -> Vec<usize> {
        match self {
            Source::Dense(s, _) => s.clone(),
            Source::Sparse(r, c, _) => vec![*r, *c],
        }
    }
}

fn key_err(path: &Path, key: &str, msg: impl Into<String>) -> DataError {
    DataError::Key {
        path: path.to_path_buf(),
        key: key.to_string(),
        msg: msg.into(),
    }
}

/// The array inside a pickled model value: ndarray, chumpy `x`, or a scipy sparse matrix.
fn pkl_source(path: &Path, key: &str, v: &PyValue) -> Result<Source> {
    match v {
        PyValue::Array(a) => dense(path, key, a),
        PyValue::Object(o) if o.class.starts_with("chumpy") => {
            match o.state.as_deref().and_then(|s| s.get("x")) {
                Some(PyValue::Array(a)) => dense(path, key, a),
                _ => Err(key_err(
                    path,
                    key,
                    format!(
                        "a {} object without an `x` array; convert the model to .npz (docs/datasets.md)",
                        o.class
                    ),
                )),
            }
        }
        PyValue::Object(o) if o.class.starts_with("scipy.sparse") => {
            let st = o
                .state
                .as_deref()
                .ok_or_else(|| key_err(path, key, format!("{} without state", o.class)))?;
            let arr = |name: &str| -> Result<Vec<f64>> {
                match st.get(name) {
                    Some(PyValue::Array(a)) => a
                        .to_f64()
                        .map_err(|m| key_err(path, key, format!("sparse `{name}`: {m}"))),
                    _ => Err(key_err(
                        path,
                        key,
                        format!("sparse matrix without `{name}`"),
                    )),
                }
            };
            let shape = st
                .get("_shape")
                .or_else(|| st.get("shape"))
                .and_then(|s| s.to_f64_nested().ok())
                .map(|(_, v)| v)
                .filter(|v| v.len() == 2)
                .ok_or_else(|| key_err(path, key, "sparse matrix without a 2-D `_shape`"))?;
            let (rows, cols) = (shape[0] as usize, shape[1] as usize);
            let (data, indices, indptr) = (arr("data")?, arr("indices")?, arr("indptr")?);
            let csc = o.class.contains("csc");
            let outer = if csc { cols } else { rows };
            let inner = if csc { rows } else { cols };
            if indptr.len() != outer + 1 || data.len() != indices.len() {
                return Err(key_err(
                    path,
                    key,
                    "sparse matrix: inconsistent indptr/indices/data",
                ));
            }
            let mut trip = Vec::with_capacity(data.len());
            for o_i in 0..outer {
                let (a, b) = (indptr[o_i] as usize, indptr[o_i + 1] as usize);
                if a > b || b > data.len() {
                    return Err(key_err(path, key, "sparse matrix: bad indptr"));
                }
                for k in a..b {
                    let i_i = indices[k] as usize;
                    if i_i >= inner {
                        return Err(key_err(path, key, "sparse matrix: index out of range"));
                    }
                    let (r, c) = if csc { (i_i, o_i) } else { (o_i, i_i) };
                    trip.push((r, c, data[k]));
                }
            }
            Ok(Source::Sparse(rows, cols, trip))
        }
        other => Err(key_err(
            path,
            key,
            format!("a {} where an array was expected", other.type_name()),
        )),
    }
}

fn dense(path: &Path, key: &str, a: &NdArray) -> Result<Source> {
    let v = a.to_f64().map_err(|m| key_err(path, key, m))?;
    Ok(Source::Dense(a.shape.clone(), v))
}

impl SmplModel {
    /// Reads a model file: `.npz` or `.pkl` (by extension; see the module doc).
    pub fn load(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        let mut get: Box<SourceFn> = match ext.as_str() {
            "npz" => {
                let mut npz = Npz::open(path)?;
                Box::new(move |k: &str| {
                    let a = npz.array(k)?;
                    dense(npz.path(), k, &a)
                })
            }
            "pkl" | "pickle" => {
                let v = pickle::load_file(path, &PKL_CLASSES)?;
                if !matches!(v, PyValue::Dict(_)) {
                    return Err(DataError::invalid(
                        path,
                        format!(
                            "an SMPL model pickle holds a dict, this one a {}",
                            v.type_name()
                        ),
                    ));
                }
                let p = path.to_path_buf();
                Box::new(move |k: &str| match v.get(k) {
                    Some(x) => pkl_source(&p, k, x),
                    None => Err(key_err(
                        &p,
                        k,
                        format!("missing (keys: [{}])", v.keys().join(", ")),
                    )),
                })
            }
            other => {
                return Err(DataError::invalid(
                    path,
                    format!("SMPL model files are .npz or .pkl, not .{other}"),
                ));
            }
        };
        Self::from_sources(path, &mut *get)
    }

    fn from_sources(path: &Path, get: &mut dyn FnMut(&str) -> Result<Source>) -> Result<Self> {
        let want = |key: &str, s: &Source, shape: &[Option<usize>]| -> Result<()> {
            let got = s.shape();
            let ok = got.len() == shape.len()
                && got
                    .iter()
                    .zip(shape)
                    .all(|(g, w)| w.is_none_or(|w| *g == w));
            if ok {
                return Ok(());
            }
            let shown: Vec<String> = shape
                .iter()
                .map(|d| d.map_or("*".into(), |d| d.to_string()))
                .collect();
            Err(key_err(
                path,
                key,
                format!("shape {got:?}: expected [{}]", shown.join(", ")),
            ))
        };
        let finite = |key: &str, v: &[f64]| -> Result<()> {
            match v.iter().position(|x| !x.is_finite()) {
                Some(i) => Err(key_err(path, key, format!("value {i} is not finite"))),
                None => Ok(()),
            }
        };
        let dense_of = |key: &str, s: Source| -> Vec<f64> {
            match s {
                Source::Dense(_, v) => v,
                Source::Sparse(r, c, t) => {
                    let mut v = vec![0.0; r * c];
                    for (i, j, x) in t {
                        v[i * c + j] += x;
                    }
                    let _ = key;
                    v
                }
            }
        };

        let vt = get("v_template")?;
        want("v_template", &vt, &[None, Some(3)])?;
        let nv = vt.shape()[0];
        if nv == 0 {
            return Err(key_err(path, "v_template", "has no vertices"));
        }
        let vt = dense_of("v_template", vt);
        finite("v_template", &vt)?;
        let v_template: Vec<Vec3> = vt.chunks_exact(3).map(Vec3::from_column_slice).collect();

        let sd = get("shapedirs")?;
        want("shapedirs", &sd, &[Some(nv), Some(3), None])?;
        let num_betas = sd.shape()[2];
        let shapedirs = dense_of("shapedirs", sd);
        finite("shapedirs", &shapedirs)?;

        let pd = get("posedirs")?;
        want("posedirs", &pd, &[Some(nv), Some(3), Some(POSE_FEATURES)])?;
        let posedirs = dense_of("posedirs", pd);
        finite("posedirs", &posedirs)?;

        let jr = get("J_regressor")?;
        want("J_regressor", &jr, &[Some(NUM_JOINTS), Some(nv)])?;
        let mut j_regressor = vec![Vec::new(); NUM_JOINTS];
        match jr {
            Source::Dense(_, v) => {
                finite("J_regressor", &v)?;
                for (i, x) in v.iter().enumerate() {
                    if *x != 0.0 {
                        j_regressor[i / nv].push((i % nv, *x));
                    }
                }
            }
            Source::Sparse(_, _, t) => {
                for (r, c, x) in t {
                    if !x.is_finite() {
                        return Err(key_err(path, "J_regressor", "value is not finite"));
                    }
                    j_regressor[r].push((c, x));
                }
                for row in &mut j_regressor {
                    row.sort_by_key(|(c, _)| *c);
                }
            }
        }
        if let Some(j) = j_regressor.iter().position(|r| r.is_empty()) {
            return Err(key_err(
                path,
                "J_regressor",
                format!("row {j} is all zeros"),
            ));
        }

        let w = get("weights")?;
        want("weights", &w, &[Some(nv), Some(NUM_JOINTS)])?;
        let w = dense_of("weights", w);
        finite("weights", &w)?;
        let mut weights = Vec::with_capacity(nv);
        for (v, row) in w.chunks_exact(NUM_JOINTS).enumerate() {
            let sum: f64 = row.iter().sum();
            if row.iter().any(|&x| x < 0.0) || (sum - 1.0).abs() > WEIGHT_SUM_TOL {
                return Err(key_err(
                    path,
                    "weights",
                    format!("vertex {v}: weights must be ≥ 0 and sum to 1 (sum {sum})"),
                ));
            }
            let mut a = [0.0; NUM_JOINTS];
            a.copy_from_slice(row);
            weights.push(a);
        }

        let kt = get("kintree_table")?;
        want("kintree_table", &kt, &[Some(2), Some(NUM_JOINTS)])?;
        let kt = dense_of("kintree_table", kt);
        for j in 0..NUM_JOINTS {
            let parent = kt[j];
            let id = kt[NUM_JOINTS + j];
            let parent_ok = match PARENTS[j] {
                None => parent < 0.0 || parent >= f64::from(u32::MAX) - 0.5,
                Some(p) => parent == p as f64,
            };
            if id != j as f64 || !parent_ok {
                return Err(key_err(
                    path,
                    "kintree_table",
                    format!("joint {j}: (parent {parent}, id {id}) is not the SMPL kinematic tree"),
                ));
            }
        }

        let f = get("f")?;
        want("f", &f, &[None, Some(3)])?;
        let f = dense_of("f", f);
        let mut faces = Vec::with_capacity(f.len() / 3);
        for (i, t) in f.chunks_exact(3).enumerate() {
            if t.iter()
                .any(|&x| !(x >= 0.0 && x < nv as f64 && x.fract() == 0.0))
            {
                return Err(key_err(
                    path,
                    "f",
                    format!("triangle {i}: vertex index out of range"),
                ));
            }
            faces.push([t[0] as u32, t[1] as u32, t[2] as u32]);
        }

        Ok(SmplModel {
            source: path.to_path_buf(),
            v_template,
            num_betas,
            shapedirs,
            posedirs,
            j_regressor,
            weights,
            faces,
            sensor_vertices: TRANSPOSE_VERTEX_IDS,
        })
    }

    /// Number of vertices V.
    pub fn vertices(&self) -> usize {
        self.v_template.len()
    }

    /// The same model with the six sensors on other vertices (e.g. DIP's ids).
    pub fn with_sensor_vertices(mut self, ids: [usize; NUM_SENSORS]) -> Self {
        self.sensor_vertices = ids;
        self
    }

    fn check_sensor_vertices(&self) -> Result<()> {
        match self.sensor_vertices.iter().find(|&&v| v >= self.vertices()) {
            Some(v) => Err(DataError::invalid(
                &self.source,
                format!(
                    "sensor vertex {v} does not exist: the model has {} vertices",
                    self.vertices()
                ),
            )),
            None => Ok(()),
        }
    }

    fn shaped_vertex(&self, v: usize, betas: &[f64]) -> Vec3 {
        let b = self.num_betas;
        let mut p = self.v_template[v];
        for (k, beta) in betas.iter().take(b).enumerate() {
            for i in 0..3 {
                p[i] += self.shapedirs[(v * 3 + i) * b + k] * beta;
            }
        }
        p
    }

    /// Shaped rest vertices `v_template + shapedirs · β`, `[V]`, model axes, metres.
    pub fn shaped_vertices(&self, betas: &[f64]) -> Vec<Vec3> {
        (0..self.vertices())
            .map(|v| self.shaped_vertex(v, betas))
            .collect()
    }

    /// Rest joints `J_regressor · v_shaped`, `[24]`, model axes, metres.
    pub fn rest_joints(&self, betas: &[f64]) -> [Vec3; NUM_JOINTS] {
        std::array::from_fn(|j| {
            self.j_regressor[j]
                .iter()
                .map(|&(v, w)| self.shaped_vertex(v, betas) * w)
                .sum()
        })
    }

    /// The skeleton of shape `β`: its rest joints and, as sensor offsets, each sensor vertex
    /// minus its joint (rest pose). Errors if a sensor vertex id is out of range.
    pub fn skeleton(&self, betas: &[f64]) -> Result<Skeleton> {
        self.check_sensor_vertices()?;
        let rest_joints = self.rest_joints(betas);
        let sensor_offsets = std::array::from_fn(|k| {
            self.shaped_vertex(self.sensor_vertices[k], betas) - rest_joints[SENSOR_JOINTS[k]]
        });
        Ok(Skeleton {
            rest_joints,
            sensor_offsets,
        })
    }

    /// World positions of vertices `ids` for one frame by LBS: global rotations `global`
    /// (`[24]`, joint rest frame → world), pelvis world position `pelvis` (metres), shape `β`.
    pub fn posed_vertices(
        &self,
        betas: &[f64],
        global: &Pose,
        pelvis: Vec3,
        ids: &[usize],
    ) -> Result<Vec<Vec3>> {
        if let Some(v) = ids.iter().find(|&&v| v >= self.vertices()) {
            return Err(DataError::invalid(
                &self.source,
                format!("vertex {v} does not exist ({} vertices)", self.vertices()),
            ));
        }
        let rest = self.rest_joints(betas);
        let shaped: Vec<Vec3> = ids.iter().map(|&v| self.shaped_vertex(v, betas)).collect();
        Ok(self.lbs(&rest, &shaped, ids, global, pelvis))
    }

    /// The whole posed mesh `[V]` (see [`posed_vertices`](Self::posed_vertices)).
    pub fn posed_mesh(&self, betas: &[f64], global: &Pose, pelvis: Vec3) -> Vec<Vec3> {
        let ids: Vec<usize> = (0..self.vertices()).collect();
        let rest = self.rest_joints(betas);
        let shaped = self.shaped_vertices(betas);
        self.lbs(&rest, &shaped, &ids, global, pelvis)
    }

    fn lbs(
        &self,
        rest: &[Vec3; NUM_JOINTS],
        shaped: &[Vec3],
        ids: &[usize],
        global: &Pose,
        pelvis: Vec3,
    ) -> Vec<Vec3> {
        let offsets: [Vec3; NUM_JOINTS] = std::array::from_fn(|j| match PARENTS[j] {
            Some(p) => rest[j] - rest[p],
            None => rest[j],
        });
        let p = fk::joint_positions_with_offsets(global, pelvis, &offsets);
        let local = fk::global_to_local(global);
        let mut feat = [0.0; POSE_FEATURES];
        for j in 1..NUM_JOINTS {
            let d: Mat3 = local[j] - Mat3::identity();
            for r in 0..3 {
                for c in 0..3 {
                    feat[9 * (j - 1) + 3 * r + c] = d[(r, c)];
                }
            }
        }
        ids.iter()
            .zip(shaped)
            .map(|(&v, s)| {
                let mut vp = *s;
                for i in 0..3 {
                    let row = &self.posedirs
                        [(v * 3 + i) * POSE_FEATURES..(v * 3 + i + 1) * POSE_FEATURES];
                    vp[i] += row.iter().zip(&feat).map(|(a, b)| a * b).sum::<f64>();
                }
                let w = &self.weights[v];
                (0..NUM_JOINTS)
                    .filter(|&j| w[j] != 0.0)
                    .map(|j| (global[j] * (vp - rest[j]) + p[j]) * w[j])
                    .sum()
            })
            .collect()
    }

    /// World positions of the six sensor vertices per frame of `motion`, `[T][6]`, metres.
    /// The motion's pelvis is taken as the model's pelvis for shape `β` (put the motion on
    /// [`skeleton`](Self::skeleton)`(β)`).
    pub fn sensor_positions(
        &self,
        betas: &[f64],
        motion: &Motion,
    ) -> Result<Vec<[Vec3; NUM_SENSORS]>> {
        self.check_sensor_vertices()?;
        let rest = self.rest_joints(betas);
        let ids = self.sensor_vertices;
        let shaped: Vec<Vec3> = ids.iter().map(|&v| self.shaped_vertex(v, betas)).collect();
        Ok(motion
            .global
            .iter()
            .zip(&motion.pelvis)
            .map(|(g, p)| {
                let v = self.lbs(&rest, &shaped, &ids, g, *p);
                std::array::from_fn(|k| v[k])
            })
            .collect())
    }

    /// Virtual IMUs on the mesh: sensor `k` at vertex `sensor_vertices[k]` (LBS), orientation
    /// the global rotation of joint `SENSOR_JOINTS[k]`, acceleration the second difference of
    /// the vertex track with smoothing `n` (world frame, m/s², gravity-free).
    pub fn synthesize(&self, betas: &[f64], motion: &Motion, n: usize) -> Result<Imu> {
        let pos = self.sensor_positions(betas, motion)?;
        Ok(imu::from_positions(motion, &pos, n))
    }
}

/// A rest-pose motion helper for tests and callers: `frames` identity poses with the pelvis at
/// `pelvis(t)` (seconds), on `skeleton`, at `fps`.
pub fn zero_pose_motion(
    skeleton: Skeleton,
    fps: f64,
    frames: usize,
    pelvis: impl Fn(f64) -> Vec3,
) -> Motion {
    Motion {
        fps,
        skeleton,
        pelvis: (0..frames).map(|t| pelvis(t as f64 / fps)).collect(),
        global: vec![identity_pose(); frames],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::Body;
    use aagc_body::rotation::axis_angle_to_matrix;
    use ndarray::{Array1, Array2, Array3, ArrayD, IxDyn};
    use ndarray_npy::{NpzReader, NpzWriter};

    /// The tolerance for mesh vs skeleton-offset synthesis in the zero pose.
    const ZERO_POSE_TOL: f64 = 1e-6;
    /// float64 arithmetic on the same formula (numpy vs Rust), metres.
    const F64_POS_TOL_M: f64 = 1e-9;

    fn fixtures() -> std::path::PathBuf {
        std::path::PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/fixtures/smpl"
        ))
    }

    fn expected(key: &str) -> ArrayD<f64> {
        let f = std::fs::File::open(fixtures().join("fake_smpl_expected.npz")).unwrap();
        NpzReader::new(f).unwrap().by_name::<_, IxDyn>(key).unwrap()
    }

    /// Acceptance: the fake model (real keys and shapes, 6890 vertices) regresses the SMPL
    /// neutral rest joints and carries TransPose's sensor vertices at joint + neutral offset;
    /// its mesh-vertex synthesis for the zero pose with an accelerating pelvis equals the
    /// skeleton-offset path on `Skeleton::smpl(Neutral)` (the independent constants) within 1e-6,
    /// for positions, orientations and accelerations. In a non-zero pose the mesh path moves the
    /// vertices with pose blend shapes and blended weights (so it really is used) and equals
    /// numpy's LBS of the same pose.
    #[test]
    fn mesh_synthesis_matches_skeleton_path_in_zero_pose() {
        let model = SmplModel::load(&fixtures().join("fake_smpl.npz")).unwrap();
        assert_eq!(
            (model.vertices(), model.num_betas, model.faces.len()),
            (6890, 10, 13776)
        );
        let neutral = Skeleton::smpl(Body::Neutral);
        let shaped = model.skeleton(&[]).unwrap();
        for j in 0..NUM_JOINTS {
            assert!(
                (shaped.rest_joints[j] - neutral.rest_joints[j]).amax() < ZERO_POSE_TOL,
                "joint {j}"
            );
        }
        let motion = zero_pose_motion(neutral.clone(), 60.0, 40, |t| {
            Vec3::new(0.3 * t * t, 0.9 + 0.05 * (6.0 * t).sin(), -0.4 * t)
        });
        let mesh = model
            .synthesize(&[0.0; 10], &motion, imu::DEFAULT_SMOOTHING)
            .unwrap();
        let skel = imu::synthesize(&motion, imu::DEFAULT_SMOOTHING);
        let mesh_pos = model.sensor_positions(&[], &motion).unwrap();
        let skel_pos = imu::sensor_positions(&motion);
        let (mut dp, mut da) = (0f64, 0f64);
        for t in 0..motion.frames() {
            for k in 0..NUM_SENSORS {
                dp = dp.max((mesh_pos[t][k] - skel_pos[t][k]).amax());
                da = da.max((mesh.acc[t][k] - skel.acc[t][k]).amax());
                assert_eq!(mesh.ori[t][k], skel.ori[t][k]);
            }
        }
        eprintln!("zero pose: max position diff {dp:.2e} m, acceleration diff {da:.2e} m/s²");
        assert!(dp < ZERO_POSE_TOL && da < ZERO_POSE_TOL);
        assert!(mesh.acc[20][5].norm() > 0.1, "the pelvis accelerates");

        // A non-zero pose: numpy's LBS (fake_smpl_expected.npz) vs ours.
        let betas: Vec<f64> = expected("betas").iter().copied().collect();
        let aa = expected("pose_axis_angle");
        let local: Pose = std::array::from_fn(|j| {
            axis_angle_to_matrix(Vec3::new(aa[[j, 0]], aa[[j, 1]], aa[[j, 2]]))
        });
        let global = fk::local_to_global(&local);
        let pel = expected("pelvis");
        let pelvis = Vec3::new(pel[[0]], pel[[1]], pel[[2]]);
        let got = model
            .posed_vertices(&betas, &global, pelvis, &TRANSPOSE_VERTEX_IDS)
            .unwrap();
        let want = expected("sensor_positions_posed");
        let rest_want = expected("rest_joints_betas");
        let rest = model.rest_joints(&betas);
        for j in 0..NUM_JOINTS {
            let w = Vec3::new(rest_want[[j, 0]], rest_want[[j, 1]], rest_want[[j, 2]]);
            assert!(
                (rest[j] - w).amax() < F64_POS_TOL_M,
                "rest joint {j} with betas"
            );
        }
        let sk = model.skeleton(&betas).unwrap();
        let offset_path = fk::joint_positions(&global, pelvis, &sk);
        let mut blend = 0f64;
        for k in 0..NUM_SENSORS {
            let w = Vec3::new(want[[k, 0]], want[[k, 1]], want[[k, 2]]);
            assert!(
                (got[k] - w).amax() < F64_POS_TOL_M,
                "sensor {k}: {} vs {w}",
                got[k]
            );
            let j = SENSOR_JOINTS[k];
            let rigid = offset_path[j] + global[j] * sk.sensor_offsets[k];
            blend = blend.max((got[k] - rigid).norm());
        }
        eprintln!("posed: mesh vs rigid offset differ by up to {blend:.3} m");
        assert!(blend > 1e-3, "pose blend shapes and weights must matter");
        let mesh = model.posed_mesh(&betas, &global, pelvis);
        assert!((mesh[TRANSPOSE_VERTEX_IDS[2]] - got[2]).amax() < F64_POS_TOL_M);
    }

    /// The original-pickle form (scipy CSC `J_regressor`, chumpy `shapedirs`, Python 2
    /// protocol 2) gives exactly the model of the same arrays stored as npz.
    #[test]
    fn pickle_model_equals_npz_model() {
        let a = SmplModel::load(&fixtures().join("tiny_smpl.pkl")).unwrap();
        let b = SmplModel::load(&fixtures().join("tiny_smpl.npz")).unwrap();
        assert_eq!(a.vertices(), 8);
        assert_eq!(
            (
                &a.v_template,
                &a.shapedirs,
                &a.posedirs,
                &a.j_regressor,
                &a.weights,
                &a.faces
            ),
            (
                &b.v_template,
                &b.shapedirs,
                &b.posedirs,
                &b.j_regressor,
                &b.weights,
                &b.faces
            )
        );
        assert_eq!(a.j_regressor[0], vec![(6, 0.25), (7, 0.75)]);
        let err = a.skeleton(&[]).unwrap_err();
        assert!(err.to_string().contains("8 vertices"), "{err}");
        let a = a.with_sensor_vertices([0, 1, 2, 3, 4, 5]);
        assert!(a.skeleton(&[0.5; 10]).is_ok());
    }

    fn write_model(path: &Path, skip: &str, bad: Option<(&str, ArrayD<f64>)>) {
        let nv = 8;
        let mut w = NpzWriter::new(std::fs::File::create(path).unwrap());
        let mut weights = Array2::<f64>::zeros((nv, 24));
        weights.column_mut(0).fill(1.0);
        let mut jr = Array2::<f64>::zeros((24, nv));
        jr.column_mut(0).fill(1.0);
        let mut kt = Array2::<f64>::zeros((2, 24));
        for j in 0..24 {
            kt[[0, j]] = PARENTS[j].map_or(-1.0, |p| p as f64);
            kt[[1, j]] = j as f64;
        }
        let arrays: Vec<(&str, ArrayD<f64>)> = vec![
            ("v_template", Array2::<f64>::zeros((nv, 3)).into_dyn()),
            ("shapedirs", Array3::<f64>::zeros((nv, 3, 10)).into_dyn()),
            ("posedirs", Array3::<f64>::zeros((nv, 3, 207)).into_dyn()),
            ("J_regressor", jr.into_dyn()),
            ("weights", weights.into_dyn()),
            ("kintree_table", kt.into_dyn()),
            ("f", Array2::<f64>::zeros((2, 3)).into_dyn()),
        ];
        for (k, a) in arrays {
            if k == skip {
                continue;
            }
            let a = match &bad {
                Some((bk, ba)) if *bk == k => ba.clone(),
                _ => a,
            };
            w.add_array(k, &a).unwrap();
        }
        w.finish().unwrap();
    }

    /// Missing keys, wrong shapes, a wrong tree, bad weights and truncation are rejected with
    /// an error naming file and key.
    #[test]
    fn bad_models_are_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let good = dir.path().join("good.npz");
        write_model(&good, "", None);
        SmplModel::load(&good).unwrap();
        let mut bad_tree = Array2::<f64>::zeros((2, 24));
        for j in 0..24 {
            bad_tree[[1, j]] = j as f64;
        }
        let mut bad_w = Array2::<f64>::zeros((8, 24));
        bad_w.column_mut(0).fill(0.9);
        type Case<'a> = (&'a str, &'a str, Option<(&'a str, ArrayD<f64>)>, &'a str);
        let cases: Vec<Case> = vec![
            ("missing posedirs", "posedirs", None, "posedirs"),
            ("missing f", "f", None, "f"),
            (
                "shapedirs 2-D",
                "",
                Some(("shapedirs", Array2::<f64>::zeros((8, 30)).into_dyn())),
                "shapedirs",
            ),
            (
                "posedirs 206",
                "",
                Some(("posedirs", Array3::<f64>::zeros((8, 3, 206)).into_dyn())),
                "posedirs",
            ),
            (
                "J_regressor 23 rows",
                "",
                Some(("J_regressor", Array2::<f64>::ones((23, 8)).into_dyn())),
                "J_regressor",
            ),
            (
                "kintree",
                "",
                Some(("kintree_table", bad_tree.into_dyn())),
                "kintree_table",
            ),
            (
                "weights sum",
                "",
                Some(("weights", bad_w.into_dyn())),
                "weights",
            ),
            (
                "NaN template",
                "",
                Some(("v_template", Array2::from_elem((8, 3), f64::NAN).into_dyn())),
                "v_template",
            ),
            (
                "1-D template",
                "",
                Some(("v_template", Array1::<f64>::zeros(24).into_dyn())),
                "v_template",
            ),
        ];
        for (i, (what, skip, bad, key)) in cases.into_iter().enumerate() {
            let p = dir.path().join(format!("bad{i}.npz"));
            write_model(&p, skip, bad);
            let err = SmplModel::load(&p).unwrap_err();
            let ok = matches!(&err, DataError::Key { key: k, path, .. } if k == key && path == &p);
            assert!(ok, "{what}: {err}");
            eprintln!("{what}: {err}");
        }
        let bytes = std::fs::read(&good).unwrap();
        let cut = dir.path().join("cut.npz");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let err = SmplModel::load(&cut).unwrap_err();
        assert!(
            matches!(&err, DataError::Invalid { path, .. } if path == &cut),
            "{err}"
        );
        let txt = dir.path().join("model.obj");
        std::fs::write(&txt, "v 0 0 0").unwrap();
        assert!(
            SmplModel::load(&txt)
                .unwrap_err()
                .to_string()
                .contains(".npz or .pkl")
        );
    }
}
