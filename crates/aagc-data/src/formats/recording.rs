//! A real six-IMU recording without ground truth, as TransPose ships its example: a folder with
//! `ori.npy [T, 6, 3, 3]` (sensor orientations, sensor → world) and `acc.npy [T, 6, 3]` (free
//! accelerations, world frame, m/s²), float32 or float64, sensors in DESIGN order (left
//! forearm, right forearm, left shank, right shank, head, pelvis — TransPose's order).
//!
//! [`read_dir`] turns it into the network input `X [T, 15, 12]` with the project's
//! normalisation ([`aagc_body::normalize::network_input`]), the same path measured datasets
//! take ([`crate::datasets::measured`]).
//!
//! # Decisions
//! - **Used as stored**: the data is calibrated into the SMPL world (+Y up) and gravity is
//!   removed (`../shared/data/SOURCES.md`: the pelvis is about identity at frame 0, the
//!   accelerations have means near 0); no axis change, no acceleration scale.
//! - **Frame rate** [`RECORDING_FPS`] = 60 Hz: the files do not state one; TransPose's example
//!   is 60 Hz, as every network input of this project.
//! - **Missing values are an error**, not filled: a non-finite value names the file, the frame
//!   and the sensor. (DIP-IMU's gap filling, [`crate::datasets::measured::fill_gaps`], is for
//!   datasets whose sensors drop out; a recording handed to `aagc render` should be complete.)
//! - **Orientations are projected onto SO(3)** after the check of
//!   [`crate::source::project_orientations`] (a matrix further than
//!   [`crate::source::ORTHONORMAL_TOL`] from orthonormal is an error naming frame and
//!   sensor): float32 storage leaves them ~1e-7 off.

use crate::formats::npz::parse_npy;
use crate::source::{RawImu, project_orientations};
use crate::{DataError, Result};
use aagc_body::imu::Imu;
use aagc_body::normalize::network_input;
use aagc_body::sensors::{NUM_SENSORS, SENSOR_NAMES};
use aagc_body::{Mat3, Vec3};
use std::path::{Path, PathBuf};

/// File name of the orientations in a recording folder.
pub const ORI_FILE: &str = "ori.npy";
/// File name of the accelerations in a recording folder.
pub const ACC_FILE: &str = "acc.npy";
/// Frame rate of a recording, Hz.
pub const RECORDING_FPS: f64 = 60.0;

/// A recording read from a folder.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// The folder.
    pub dir: PathBuf,
    /// Frame rate, Hz ([`RECORDING_FPS`]).
    pub fps: f64,
    /// The sensor data, sensor order, orientations projected onto SO(3): `ori [T][6]` (sensor
    /// → world), `acc [T][6]` (world, m/s², gravity removed).
    pub imu: Imu,
    /// Network input `X [T, 15, 12]`, flat row-major f32 (pelvis frame, m/s²).
    pub x: Vec<f32>,
}

impl Recording {
    /// Number of frames T.
    pub fn frames(&self) -> usize {
        self.imu.frames()
    }
}

/// Whether `dir` looks like a recording folder (holds `ori.npy` and `acc.npy`).
pub fn is_recording_dir(dir: &Path) -> bool {
    dir.join(ORI_FILE).is_file() && dir.join(ACC_FILE).is_file()
}

/// Reads `file` as a numeric npy of shape `[T, ..tail]`: `(T, values in C order)`.
fn read_npy(file: &Path, tail: &[usize], layout: &str) -> Result<(usize, Vec<f64>)> {
    if !file.exists() {
        return Err(DataError::invalid(
            file,
            format!(
                "missing: a recording folder holds {ORI_FILE} [T, 6, 3, 3] and {ACC_FILE} [T, 6, 3]"
            ),
        ));
    }
    let bytes = crate::limits::read_file(file, crate::limits::MAX_INPUT_FILE_BYTES)?;
    let a = parse_npy(&bytes).map_err(|m| DataError::invalid(file, m))?;
    if a.shape.len() != tail.len() + 1 || a.shape[1..] != *tail {
        return Err(DataError::invalid(
            file,
            format!("shape {:?}, expected {layout}", a.shape),
        ));
    }
    if a.fortran_order {
        return Err(DataError::invalid(
            file,
            "Fortran-ordered array: save it C-ordered (numpy.ascontiguousarray)",
        ));
    }
    let v = a.to_f64().map_err(|m| DataError::invalid(file, m))?;
    Ok((a.shape[0], v))
}

/// The arrays of a recording folder as stored, values unchecked: frames `T`, `ori [T, 6, 9]`
/// (row-major matrices) and `acc [T, 6, 3]`, flat.
///
/// # Errors
/// Either file missing, not an npy, of the wrong shape or Fortran-ordered; the two files with
/// different frame counts; no frames.
pub fn read_raw(dir: &Path) -> Result<(usize, Vec<f64>, Vec<f64>)> {
    let (t_ori, ori) = read_npy(&dir.join(ORI_FILE), &[NUM_SENSORS, 3, 3], "[T, 6, 3, 3]")?;
    let (t_acc, acc) = read_npy(&dir.join(ACC_FILE), &[NUM_SENSORS, 3], "[T, 6, 3]")?;
    if t_ori != t_acc {
        return Err(DataError::invalid(
            dir,
            format!("{ORI_FILE} has {t_ori} frames, {ACC_FILE} has {t_acc}"),
        ));
    }
    if t_ori == 0 {
        return Err(DataError::invalid(dir, "the recording has no frames"));
    }
    Ok((t_ori, ori, acc))
}

/// Reads the recording in `dir` (`ori.npy`, `acc.npy`; see the module doc).
///
/// Errors name the file: missing, not an npy, wrong shape, a non-finite value (frame and
/// sensor), an orientation that is not a rotation, the two files with different frame counts,
/// or no frames.
pub fn read_dir(dir: &Path) -> Result<Recording> {
    let (ori_path, acc_path) = (dir.join(ORI_FILE), dir.join(ACC_FILE));
    let (t_ori, ori, acc) = read_raw(dir)?;
    let non_finite = |path: &Path, t: usize, k: usize, what: &str| DataError::Frame {
        path: path.to_path_buf(),
        frame: t,
        msg: format!("sensor {k} ({}): non-finite {what}", SENSOR_NAMES[k]),
    };
    let mut raw = RawImu {
        ori: Vec::with_capacity(t_ori),
        acc: Vec::with_capacity(t_ori),
    };
    for t in 0..t_ori {
        let mut o = [Mat3::identity(); NUM_SENSORS];
        let mut a = [Vec3::zeros(); NUM_SENSORS];
        for k in 0..NUM_SENSORS {
            let m = &ori[(t * NUM_SENSORS + k) * 9..][..9];
            if m.iter().any(|v| !v.is_finite()) {
                return Err(non_finite(&ori_path, t, k, "orientation"));
            }
            o[k] = Mat3::from_fn(|i, j| m[3 * i + j]);
            let v = &acc[(t * NUM_SENSORS + k) * 3..][..3];
            if v.iter().any(|v| !v.is_finite()) {
                return Err(non_finite(&acc_path, t, k, "acceleration"));
            }
            a[k] = Vec3::new(v[0], v[1], v[2]);
        }
        raw.ori.push(o);
        raw.acc.push(a);
    }
    project_orientations(&mut raw).map_err(|m| DataError::invalid(&ori_path, m))?;
    let imu = Imu {
        fps: RECORDING_FPS,
        ori: raw.ori,
        acc: raw.acc,
    };
    let x = network_input(&imu);
    Ok(Recording {
        dir: dir.to_path_buf(),
        fps: RECORDING_FPS,
        imu,
        x,
    })
}

/// A recording as CSV ([`read_csv`]): frames, orientations `[T, 6, 3, 3]` and accelerations
/// `[T, 6, 3]` flat, row-major, and the time column if there is one (seconds).
pub type CsvRecording = (usize, Vec<f64>, Vec<f64>, Option<Vec<f64>>);

/// Reads a recording from a CSV file with a header row that declares the columns, in any order
/// (other columns are ignored): `time` (or `t`, seconds; optional), and per sensor, named as
/// [`SENSOR_NAMES`] (`left_forearm`, …, `pelvis`), either a quaternion `<name>_qw, _qx, _qy,
/// _qz` (sensor → world, wxyz) or a matrix `<name>_r00 … _r22` (row-major), and the
/// acceleration `<name>_ax, _ay, _az` (m/s², world frame). Separators: comma, semicolon or tab;
/// an empty cell or `nan` reads as NaN (for the checks to find). Quaternions are turned into
/// matrices as given (a non-unit one gives a non-rotation, which the checks name).
///
/// # Errors
/// No header, a missing column (named), a cell that is not a number (row and column), rows of
/// different lengths, no rows.
pub fn read_csv(path: &Path) -> Result<CsvRecording> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    let (_, header) = lines
        .next()
        .ok_or_else(|| DataError::invalid(path, "empty: no header row"))?;
    let sep = [',', ';', '\t']
        .into_iter()
        .max_by_key(|c| header.matches(*c).count())
        .unwrap_or(',');
    let names: Vec<String> = header
        .split(sep)
        .map(|h| h.trim().trim_matches('"').to_ascii_lowercase())
        .collect();
    let col = |name: &str| names.iter().position(|n| n == name);
    let need = |name: String| {
        col(&name).ok_or_else(|| {
            DataError::invalid(
                path,
                format!(
                    "no column `{name}` in the header (columns: {}); see aagc check-recording \
                     --help for the names",
                    names.join(", ")
                ),
            )
        })
    };
    let time = col("time").or_else(|| col("t"));
    enum Ori {
        Quat([usize; 4]),
        Mat([usize; 9]),
    }
    let mut sensors = Vec::with_capacity(NUM_SENSORS);
    for name in SENSOR_NAMES {
        let ori = if col(&format!("{name}_qw")).is_some() {
            let mut q = [0; 4];
            for (i, c) in ["w", "x", "y", "z"].iter().enumerate() {
                q[i] = need(format!("{name}_q{c}"))?;
            }
            Ori::Quat(q)
        } else {
            let mut m = [0; 9];
            for (e, slot) in m.iter_mut().enumerate() {
                *slot = need(format!("{name}_r{}{}", e / 3, e % 3)).map_err(|_| {
                    DataError::invalid(
                        path,
                        format!(
                            "no orientation columns for {name}: give `{name}_qw … {name}_qz` \
                             (wxyz) or `{name}_r00 … {name}_r22` (columns: {})",
                            names.join(", ")
                        ),
                    )
                })?;
            }
            Ori::Mat(m)
        };
        let mut a = [0; 3];
        for (i, c) in ["x", "y", "z"].iter().enumerate() {
            a[i] = need(format!("{name}_a{c}"))?;
        }
        sensors.push((ori, a));
    }
    let (mut ori, mut acc, mut times) = (Vec::new(), Vec::new(), Vec::new());
    let mut frames = 0;
    for (line_no, line) in lines {
        let cells: Vec<&str> = line.split(sep).map(str::trim).collect();
        if cells.len() != names.len() {
            return Err(DataError::invalid(
                path,
                format!(
                    "line {}: {} cells, the header has {}",
                    line_no + 1,
                    cells.len(),
                    names.len()
                ),
            ));
        }
        let cell = |c: usize| -> Result<f64> {
            let v = cells[c].trim_matches('"');
            if v.is_empty() || v.eq_ignore_ascii_case("nan") {
                return Ok(f64::NAN);
            }
            v.parse::<f64>().map_err(|_| {
                DataError::invalid(
                    path,
                    format!(
                        "line {}, column `{}`: `{v}` is not a number",
                        line_no + 1,
                        names[c]
                    ),
                )
            })
        };
        if let Some(c) = time {
            times.push(cell(c)?);
        }
        for (o, a) in &sensors {
            let m = match o {
                Ori::Quat(q) => {
                    let [w, x, y, z] = [cell(q[0])?, cell(q[1])?, cell(q[2])?, cell(q[3])?];
                    [
                        w * w + x * x - y * y - z * z,
                        2.0 * (x * y - w * z),
                        2.0 * (x * z + w * y),
                        2.0 * (x * y + w * z),
                        w * w - x * x + y * y - z * z,
                        2.0 * (y * z - w * x),
                        2.0 * (x * z - w * y),
                        2.0 * (y * z + w * x),
                        w * w - x * x - y * y + z * z,
                    ]
                }
                Ori::Mat(m) => {
                    let mut out = [0.0; 9];
                    for (e, &c) in m.iter().enumerate() {
                        out[e] = cell(c)?;
                    }
                    out
                }
            };
            ori.extend_from_slice(&m);
            for &c in a {
                acc.push(cell(c)?);
            }
        }
        frames += 1;
    }
    if frames == 0 {
        return Err(DataError::invalid(path, "the recording has no rows"));
    }
    Ok((frames, ori, acc, time.map(|_| times)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::graph::NUM_NODES;
    use aagc_body::normalize::INPUT_FEATURES;
    use aagc_body::rotation::axis_angle_to_matrix;
    use aagc_body::sensors::{PELVIS_SENSOR, SENSOR_NODES};
    use ndarray::{Array3, Array4};

    /// f32 storage of the inputs and the network tensor.
    const F32_TOL: f64 = 1e-5;

    fn real_dir() -> Option<PathBuf> {
        Some(crate::test_data::shared_data()?.join("imu/transpose_example"))
    }

    /// Writes a `t`-frame recording: sensor k rotated by `0.1 (k + 1) + 0.01 t` rad about a
    /// fixed axis, acceleration `(k, t, −1)` m/s².
    fn write_pair(dir: &Path, t: usize) -> (Array4<f32>, Array3<f32>) {
        let mut ori = Array4::<f32>::zeros((t, NUM_SENSORS, 3, 3));
        let mut acc = Array3::<f32>::zeros((t, NUM_SENSORS, 3));
        for f in 0..t {
            for k in 0..NUM_SENSORS {
                let angle = 0.1 * (k + 1) as f64 + 0.01 * f as f64;
                let r = axis_angle_to_matrix(Vec3::new(0.6, 0.0, 0.8) * angle);
                for i in 0..3 {
                    for j in 0..3 {
                        ori[[f, k, i, j]] = r[(i, j)] as f32;
                    }
                }
                acc[[f, k, 0]] = k as f32;
                acc[[f, k, 1]] = f as f32;
                acc[[f, k, 2]] = -1.0;
            }
        }
        ndarray_npy::write_npy(dir.join(ORI_FILE), &ori).unwrap();
        ndarray_npy::write_npy(dir.join(ACC_FILE), &acc).unwrap();
        (ori, acc)
    }

    /// `R_pᵀ R_k` and `R_pᵀ (a_k − a_p)` from the arrays, by hand (the independent path).
    fn expected(ori: &Array4<f32>, acc: &Array3<f32>, f: usize, k: usize) -> (Mat3, Vec3) {
        let m = |s: usize| Mat3::from_fn(|i, j| f64::from(ori[[f, s, i, j]]));
        let v = |s: usize| Vec3::from_fn(|i, _| f64::from(acc[[f, s, i]]));
        let rp = m(PELVIS_SENSOR).transpose();
        (rp * m(k), rp * (v(k) - v(PELVIS_SENSOR)))
    }

    fn check_x(rec: &Recording, ori: &Array4<f32>, acc: &Array3<f32>, frames: &[usize]) {
        for &f in frames {
            for k in 0..NUM_SENSORS - 1 {
                let (r, a) = expected(ori, acc, f, k);
                let base = (f * NUM_NODES + SENSOR_NODES[k]) * INPUT_FEATURES;
                let x = &rec.x[base..base + INPUT_FEATURES];
                for i in 0..3 {
                    for j in 0..3 {
                        let d = (f64::from(x[3 * i + j]) - r[(i, j)]).abs();
                        assert!(d < F32_TOL, "frame {f} sensor {k} R[{i}{j}]: {d}");
                    }
                    let d = (f64::from(x[9 + i]) - a[i]).abs();
                    assert!(
                        d < F32_TOL * a.norm().max(1.0),
                        "frame {f} sensor {k} a[{i}]: {d}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_tiny_pair_gives_the_hand_normalised_input() {
        let dir = tempfile::tempdir().unwrap();
        let (ori, acc) = write_pair(dir.path(), 5);
        assert!(is_recording_dir(dir.path()));
        let rec = read_dir(dir.path()).unwrap();
        assert_eq!(rec.frames(), 5);
        assert_eq!(rec.fps, 60.0);
        assert_eq!(rec.x.len(), 5 * NUM_NODES * INPUT_FEATURES);
        check_x(&rec, &ori, &acc, &[0, 2, 4]);
        // Nodes without a sensor are zero.
        let sensored: Vec<usize> = SENSOR_NODES.to_vec();
        for n in (0..NUM_NODES).filter(|n| !sensored.contains(n)) {
            let base = (3 * NUM_NODES + n) * INPUT_FEATURES;
            assert!(
                rec.x[base..base + INPUT_FEATURES].iter().all(|&v| v == 0.0),
                "node {n}"
            );
        }
        // float64 files are read as well.
        let d64 = tempfile::tempdir().unwrap();
        ndarray_npy::write_npy(d64.path().join(ORI_FILE), &ori.mapv(f64::from)).unwrap();
        ndarray_npy::write_npy(d64.path().join(ACC_FILE), &acc.mapv(f64::from)).unwrap();
        let rec64 = read_dir(d64.path()).unwrap();
        check_x(&rec64, &ori, &acc, &[1, 3]);
    }

    #[test]
    fn bad_folders_give_errors_naming_file_frame_and_sensor() {
        type Edit = fn(&Path);
        let cases: [(&str, Edit, &str); 7] = [
            (
                "missing acc",
                |d| std::fs::remove_file(d.join(ACC_FILE)).unwrap(),
                "acc.npy: missing",
            ),
            (
                "missing ori",
                |d| std::fs::remove_file(d.join(ORI_FILE)).unwrap(),
                "ori.npy: missing",
            ),
            (
                "wrong shape",
                |d| {
                    ndarray_npy::write_npy(d.join(ACC_FILE), &Array3::<f32>::zeros((5, 5, 3)))
                        .unwrap()
                },
                "acc.npy: shape [5, 5, 3], expected [T, 6, 3]",
            ),
            (
                "frame counts",
                |d| {
                    ndarray_npy::write_npy(d.join(ACC_FILE), &Array3::<f32>::zeros((4, 6, 3)))
                        .unwrap()
                },
                "ori.npy has 5 frames, acc.npy has 4",
            ),
            (
                "NaN acceleration",
                |d| {
                    let mut a = Array3::<f32>::zeros((5, 6, 3));
                    a[[3, 2, 1]] = f32::NAN;
                    ndarray_npy::write_npy(d.join(ACC_FILE), &a).unwrap()
                },
                "acc.npy: frame 3: sensor 2 (left_shank): non-finite acceleration",
            ),
            (
                "NaN orientation",
                |d| {
                    let mut o = Array4::<f32>::zeros((5, 6, 3, 3));
                    o[[1, 4, 0, 0]] = f32::NAN;
                    ndarray_npy::write_npy(d.join(ORI_FILE), &o).unwrap()
                },
                "ori.npy: frame 1: sensor 4 (head): non-finite orientation",
            ),
            (
                "not a rotation",
                |d| {
                    let o = Array4::<f32>::zeros((5, 6, 3, 3));
                    ndarray_npy::write_npy(d.join(ORI_FILE), &o).unwrap()
                },
                "frame 0, sensor 0 (left_forearm): orientation is not a rotation",
            ),
        ];
        for (what, edit, want) in cases {
            let dir = tempfile::tempdir().unwrap();
            write_pair(dir.path(), 5);
            edit(dir.path());
            let e = read_dir(dir.path()).unwrap_err().to_string();
            assert!(e.contains(want), "{what}: `{e}` lacks `{want}`");
        }
        let empty = tempfile::tempdir().unwrap();
        write_pair(empty.path(), 0);
        let e = read_dir(empty.path()).unwrap_err().to_string();
        assert!(e.contains("no frames"), "{e}");
        std::fs::write(empty.path().join(ORI_FILE), b"not numpy").unwrap();
        let e = read_dir(empty.path()).unwrap_err().to_string();
        assert!(e.contains("ori.npy") && e.contains("bad magic"), "{e}");
    }

    #[test]
    fn the_transpose_example_reads_as_stated_in_sources() {
        let Some(dir) = real_dir() else { return };
        let rec = read_dir(&dir).unwrap();
        // SOURCES.md: 1760 frames at 60 Hz (29.3 s), pelvis about identity at frame 0,
        // accelerations with means about 0.
        assert_eq!(rec.frames(), 1760);
        assert_eq!(rec.x.len(), 1760 * NUM_NODES * INPUT_FEATURES);
        let ori: Array4<f32> = ndarray_npy::read_npy(dir.join(ORI_FILE)).unwrap();
        let acc: Array3<f32> = ndarray_npy::read_npy(dir.join(ACC_FILE)).unwrap();
        check_x(&rec, &ori, &acc, &[0, 1, 600, 1759]);
        // "About identity": 9.2° measured with numpy; a transposed or re-axed matrix would be
        // far off (a swap of two axes is 90° or more).
        const PELVIS_AT_START_MAX_DEG: f64 = 15.0;
        let dev =
            aagc_body::rotation::geodesic_angle(&rec.imu.ori[0][PELVIS_SENSOR], &Mat3::identity())
                .to_degrees();
        assert!(
            dev < PELVIS_AT_START_MAX_DEG,
            "pelvis at frame 0 is {dev}° from identity"
        );
        // Gravity removed: mean acceleration per sensor well below g (0.13 to 0.84 m/s² measured).
        const MEAN_ACC_TOL: f64 = 1.0;
        for k in 0..NUM_SENSORS {
            let m: Vec3 = rec.imu.acc.iter().map(|a| a[k]).sum::<Vec3>() / rec.frames() as f64;
            assert!(
                m.norm() < MEAN_ACC_TOL,
                "sensor {k}: mean acceleration {m:?}"
            );
        }
        eprintln!(
            "transpose_example: {} frames, pelvis {dev:.2}° from identity at frame 0",
            rec.frames()
        );
    }
}
