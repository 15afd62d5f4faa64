//! What looks wrong in a user's six-IMU recording (`aagc check-recording DIR`): the folder
//! layout of [`crate::formats::recording`] (`ori.npy [T, 6, 3, 3]`, `acc.npy [T, 6, 3]`),
//! read as stored and checked against what a session and the network expect (calibrated
//! bone orientations, sensor → world, and free accelerations in m/s², world frame, at 60 Hz).
//!
//! Each check gives a [`Finding`]: a **problem** is input a session refuses or the network
//! would get wrong (non-finite values, matrices that are not rotations, gravity left in, g
//! units, a rate other than 60 Hz); a **warning** is something that is often a mistake
//! (repeated frames, a sensor that never moves, orientation jumps, accelerations too small for
//! m/s²). Thresholds are constants below, each with its reason.

use std::path::Path;

use aagc_body::Mat3;
use aagc_body::rotation::geodesic_angle;
use aagc_body::sensors::{NUM_SENSORS, SENSOR_NAMES};

use crate::Result;
use crate::formats::recording::{RECORDING_FPS, read_csv, read_raw};

/// Largest entry of `|RᵀR − I|` and `|det R − 1|` a session accepts (its
/// `ROTATION_TOL`).
pub const ROTATION_TOL: f64 = 1e-3;
/// A mean acceleration whose norm lies in this range (m/s²) is gravity left in: a recording's
/// mean free acceleration is near 0 (the body does not keep accelerating one way).
pub const GRAVITY_MS2: (f64, f64) = (8.0, 11.6);
/// The same in g units (mean norm about 1).
pub const GRAVITY_G: (f64, f64) = (0.8, 1.2);
/// Free accelerations of a moving person in m/s² reach several m/s² (walking ~2–5, arms
/// more); a largest value below this (with the orientations moving) suggests g units.
pub const SMALL_MAX_MS2: f64 = 2.0;
/// A sensor whose orientation stays within this angle of its first (degrees) …
pub const STILL_DEG: f64 = 2.0;
/// … and whose accelerations vary less than this (standard deviation, m/s²) never moves.
pub const STILL_ACC_STD: f64 = 0.05;
/// A frame-to-frame rotation above this (degrees; 3600°/s at 60 Hz, beyond any limb) is a
/// jump: a convention flip, a sensor swap or lost frames.
pub const JUMP_DEG: f64 = 60.0;

/// How serious a finding is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Nothing wrong found by this check.
    Ok,
    /// Often a mistake; the recording still runs.
    Warning,
    /// A session refuses the input, or the network would get the wrong input.
    Problem,
}

impl Level {
    /// `ok`, `warning` or `PROBLEM` (as printed).
    pub fn word(self) -> &'static str {
        match self {
            Level::Ok => "ok",
            Level::Warning => "warning",
            Level::Problem => "PROBLEM",
        }
    }
}

/// One check's result.
#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    /// The check (`values`, `rotations`, `gravity`, `units`, `rate`, `repeats`, `still`,
    /// `jumps`).
    pub check: &'static str,
    /// Its level.
    pub level: Level,
    /// What was found, naming sensors and frames.
    pub msg: String,
}

/// Every check of one recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// Frames.
    pub frames: usize,
    /// The rate declared for the recording (Hz).
    pub fps: f64,
    /// One finding per check, in check order.
    pub findings: Vec<Finding>,
}

impl Report {
    /// The worst level of any finding.
    pub fn worst(&self) -> Level {
        self.findings
            .iter()
            .map(|f| f.level)
            .max()
            .unwrap_or(Level::Ok)
    }
}

fn sensor(k: usize) -> String {
    format!("sensor {k} ({})", SENSOR_NAMES[k])
}

/// Per sensor: frames where the check fired, the first and a detail.
struct Hits {
    count: usize,
    first: usize,
    detail: String,
}

fn hits_msg(what: &str, hits: &[Option<Hits>], frames: usize) -> Option<String> {
    let parts: Vec<String> = hits
        .iter()
        .enumerate()
        .filter_map(|(k, h)| {
            h.as_ref().map(|h| {
                format!(
                    "{}: {} of {frames} frames, first {}{}",
                    sensor(k),
                    h.count,
                    h.first,
                    if h.detail.is_empty() {
                        String::new()
                    } else {
                        format!(" ({})", h.detail)
                    }
                )
            })
        })
        .collect();
    (!parts.is_empty()).then(|| format!("{what}: {}", parts.join("; ")))
}

/// Checks the recording in `dir`, declared to run at `fps` Hz.
///
/// # Errors
/// The folder is not a readable recording (missing files, not npy, wrong shapes, frame
/// counts that differ, no frames), as [`read_raw`] says.
pub fn check_dir(dir: &Path, fps: f64) -> Result<Report> {
    let (frames, ori, acc) = read_raw(dir)?;
    Ok(check_arrays(frames, &ori, &acc, fps, None))
}

/// Checks a recording in a CSV file with declared columns ([`read_csv`]); with a time column
/// the rate is measured from it (and `fps` is only the fallback), and gaps are found.
///
/// # Errors
/// As [`read_csv`].
pub fn check_csv(path: &Path, fps: f64) -> Result<Report> {
    let (frames, ori, acc, times) = read_csv(path)?;
    Ok(check_arrays(frames, &ori, &acc, fps, times.as_deref()))
}

/// A time step more than this times the median step is a gap (dropped samples).
pub const GAP_FACTOR: f64 = 1.5;
/// A measured rate within this fraction of 60 Hz is 60 Hz.
pub const RATE_REL_TOL: f64 = 0.01;

/// The checks on arrays: `ori [T, 6, 3, 3]`, `acc [T, 6, 3]` flat, optional times (seconds).
fn check_arrays(
    frames: usize,
    ori: &[f64],
    acc: &[f64],
    fps: f64,
    times: Option<&[f64]>,
) -> Report {
    let mat = |t: usize, k: usize| -> Mat3 {
        let m = &ori[(t * NUM_SENSORS + k) * 9..][..9];
        Mat3::from_fn(|i, j| m[3 * i + j])
    };
    let vec = |t: usize, k: usize| -> [f64; 3] {
        let a = &acc[(t * NUM_SENSORS + k) * 3..][..3];
        [a[0], a[1], a[2]]
    };
    let finite = |t: usize, k: usize| {
        ori[(t * NUM_SENSORS + k) * 9..][..9]
            .iter()
            .chain(&acc[(t * NUM_SENSORS + k) * 3..][..3])
            .all(|v| v.is_finite())
    };
    let mut findings = Vec::new();
    let mut push = |check, level, msg: String| {
        findings.push(Finding { check, level, msg });
    };

    // Non-finite values.
    let bad: Vec<Option<Hits>> = (0..NUM_SENSORS)
        .map(|k| {
            let ts: Vec<usize> = (0..frames).filter(|&t| !finite(t, k)).collect();
            ts.first().map(|&first| Hits {
                count: ts.len(),
                first,
                detail: String::new(),
            })
        })
        .collect();
    match hits_msg("NaN or infinite values", &bad, frames) {
        Some(m) => push(
            "values",
            Level::Problem,
            format!("{m}: a session refuses such frames; drop or fill them before streaming"),
        ),
        None => push("values", Level::Ok, "every value is finite".into()),
    }

    // Rotations.
    let rot: Vec<Option<Hits>> = (0..NUM_SENSORS)
        .map(|k| {
            let mut h: Option<Hits> = None;
            let mut worst = 0.0f64;
            let mut reflection = false;
            for t in (0..frames).filter(|&t| finite(t, k)) {
                let r = mat(t, k);
                let off = (r.transpose() * r - Mat3::identity()).abs().max();
                let det = r.determinant();
                if off > ROTATION_TOL || (det - 1.0).abs() > ROTATION_TOL {
                    worst = worst.max(off.max((det - 1.0).abs()));
                    reflection |= det < 0.0;
                    let e = h.get_or_insert(Hits {
                        count: 0,
                        first: t,
                        detail: String::new(),
                    });
                    e.count += 1;
                }
            }
            if let Some(e) = h.as_mut() {
                e.detail = if reflection {
                    "determinant −1: a reflection, a left-handed frame mixed with a right-handed one"
                        .into()
                } else {
                    format!("largest deviation {worst:.3}: not orthonormal, scaled or not normalised")
                };
            }
            h
        })
        .collect();
    match hits_msg("orientations that are not rotations", &rot, frames) {
        Some(m) => push(
            "rotations",
            Level::Problem,
            format!("{m}; a session accepts |RᵀR − I| and |det R − 1| up to {ROTATION_TOL}"),
        ),
        None => push(
            "rotations",
            Level::Ok,
            format!("every orientation is a rotation (within {ROTATION_TOL})"),
        ),
    }

    // Gravity and units, from each sensor's mean and largest acceleration.
    let moves = |k: usize| (1..frames).any(|t| geodesic_angle(&mat(0, k), &mat(t, k)) > 0.2);
    let mut gravity = Vec::new();
    let mut g_units = Vec::new();
    let mut small = Vec::new();
    for k in 0..NUM_SENSORS {
        let ts: Vec<usize> = (0..frames).filter(|&t| finite(t, k)).collect();
        if ts.is_empty() {
            continue;
        }
        let mut mean = [0.0; 3];
        let mut max = 0.0f64;
        for &t in &ts {
            let a = vec(t, k);
            (0..3).for_each(|i| mean[i] += a[i] / ts.len() as f64);
            max = max.max((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt());
        }
        let norm = (mean[0] * mean[0] + mean[1] * mean[1] + mean[2] * mean[2]).sqrt();
        let m = format!(
            "{}: mean ({:.2}, {:.2}, {:.2}), norm {norm:.2}",
            sensor(k),
            mean[0],
            mean[1],
            mean[2]
        );
        if (GRAVITY_MS2.0..=GRAVITY_MS2.1).contains(&norm) {
            gravity.push(m);
        } else if (GRAVITY_G.0..=GRAVITY_G.1).contains(&norm) && max < 2.0 * GRAVITY_G.1 {
            g_units.push(m);
        } else if max < SMALL_MAX_MS2 && moves(k) {
            small.push(format!("{}: largest {max:.2}", sensor(k)));
        }
    }
    if gravity.is_empty() {
        push(
            "gravity",
            Level::Ok,
            "no sensor's mean acceleration is gravity".into(),
        );
    } else {
        push(
            "gravity",
            Level::Problem,
            format!(
                "gravity is left in: {}; the network takes free acceleration (gravity \
                 removed) in the world frame: subtract (0, 9.81, 0) m/s² in the world frame \
                 (+Y up), or attach a calibration with gravity removal",
                gravity.join("; ")
            ),
        );
    }
    if !g_units.is_empty() {
        push(
            "units",
            Level::Problem,
            format!(
                "accelerations look like g with gravity left in: {}; multiply by 9.81 for m/s² \
                 and remove gravity",
                g_units.join("; ")
            ),
        );
    } else if !small.is_empty() {
        push(
            "units",
            Level::Warning,
            format!(
                "accelerations are small for m/s² while the sensors turn: {}; are they in g? \
                 (multiply by 9.81)",
                small.join("; ")
            ),
        );
    } else {
        push(
            "units",
            Level::Ok,
            "accelerations are in the range of m/s²".into(),
        );
    }

    // Rate: measured from the time column if there is one, else as declared.
    let measured = times.and_then(|ts| {
        let mut dt: Vec<f64> = ts.windows(2).map(|w| w[1] - w[0]).collect();
        let back = dt.iter().position(|d| !(d.is_finite() && *d > 0.0));
        dt.sort_by(f64::total_cmp);
        let median = *dt.get(dt.len() / 2)?;
        let gaps: Vec<(usize, f64)> = ts
            .windows(2)
            .enumerate()
            .filter(|(_, w)| w[1] - w[0] > GAP_FACTOR * median)
            .map(|(i, w)| (i + 1, w[1] - w[0]))
            .collect();
        Some((median, back, gaps))
    });
    let fps = match measured {
        Some((median, _, _)) if median > 0.0 => 1.0 / median,
        _ => fps,
    };
    if let Some((median, back, gaps)) = &measured {
        if let Some(i) = back {
            push(
                "timestamps",
                Level::Problem,
                format!(
                    "the time column does not increase at row {} (a repeated or earlier time): \
                     sort the samples, drop repeats",
                    i + 1
                ),
            );
        } else if gaps.is_empty() {
            push(
                "timestamps",
                Level::Ok,
                format!("increasing, median step {:.2} ms, no gaps", 1e3 * median),
            );
        } else {
            let (first, _) = gaps[0];
            let longest = gaps.iter().map(|g| g.1).fold(0.0, f64::max);
            push(
                "timestamps",
                Level::Warning,
                format!(
                    "{} gap(s) longer than {GAP_FACTOR} × the median step {:.2} ms, first before \
                     row {first}, longest {:.1} ms: dropped samples; push with timestamps \
                     (push_at) to bridge them",
                    gaps.len(),
                    1e3 * median,
                    1e3 * longest
                ),
            );
        }
    }
    if (fps - RECORDING_FPS).abs() > RATE_REL_TOL * RECORDING_FPS {
        push(
            "rate",
            Level::Problem,
            format!(
                "{} {fps:.1} Hz ({frames} frames, {:.1} s); the model runs at \
                 {RECORDING_FPS} Hz: resample the recording to {RECORDING_FPS} Hz first, or \
                 push the samples with their timestamps (push_at), which resamples",
                if measured.is_some() {
                    "measured"
                } else {
                    "declared"
                },
                frames as f64 / fps
            ),
        );
    } else {
        push(
            "rate",
            Level::Ok,
            format!(
                "{RECORDING_FPS} Hz ({frames} frames, {:.1} s)",
                frames as f64 / fps
            ),
        );
    }

    // Repeated readings: a sensor whose orientation and acceleration equal the previous
    // frame's bit for bit (a dropped packet filled by repetition).
    let same = |t: usize, k: usize| {
        let o = |t: usize| &ori[(t * NUM_SENSORS + k) * 9..][..9];
        let a = |t: usize| &acc[(t * NUM_SENSORS + k) * 3..][..3];
        o(t) == o(t - 1) && a(t) == a(t - 1)
    };
    let repeats: Vec<Option<Hits>> = (0..NUM_SENSORS)
        .map(|k| {
            let (mut count, mut first, mut run, mut longest) = (0, None, 0, 0);
            for t in 1..frames {
                if same(t, k) {
                    count += 1;
                    first.get_or_insert(t);
                    run += 1;
                    longest = longest.max(run);
                } else {
                    run = 0;
                }
            }
            first.map(|first| Hits {
                count,
                first,
                detail: format!("longest run {longest}"),
            })
        })
        .collect();
    // A sensor that repeats in every frame is reported by the stillness check.
    let repeats: Vec<Option<Hits>> = repeats
        .into_iter()
        .map(|h| h.filter(|h| h.count + 1 < frames))
        .collect();
    match hits_msg(
        "readings repeated from the previous frame",
        &repeats,
        frames,
    ) {
        Some(m) => push(
            "repeats",
            Level::Warning,
            format!("{m}: dropped packets filled by repetition? (stream at a steady 60 Hz)"),
        ),
        None => push("repeats", Level::Ok, "no sensor repeats a reading".into()),
    }

    // Sensors that never move.
    let still: Vec<String> = (0..NUM_SENSORS)
        .filter(|&k| (0..frames).all(|t| finite(t, k)))
        .filter(|&k| {
            let turn = (1..frames)
                .map(|t| geodesic_angle(&mat(0, k), &mat(t, k)))
                .fold(0.0f64, f64::max);
            let mut mean = [0.0; 3];
            (0..frames).for_each(|t| {
                let a = vec(t, k);
                (0..3).for_each(|i| mean[i] += a[i] / frames as f64);
            });
            let var = (0..frames)
                .map(|t| {
                    let a = vec(t, k);
                    (0..3).map(|i| (a[i] - mean[i]).powi(2)).sum::<f64>()
                })
                .sum::<f64>()
                / frames as f64;
            turn.to_degrees() < STILL_DEG && var.sqrt() < STILL_ACC_STD
        })
        .map(sensor)
        .collect();
    if still.is_empty() {
        push("still", Level::Ok, "every sensor moves".into());
    } else {
        push(
            "still",
            Level::Warning,
            format!(
                "{} never move (within {STILL_DEG}° and {STILL_ACC_STD} m/s²): not attached, \
                 not streaming, or the recording is of a still subject",
                still.join(", ")
            ),
        );
    }

    // Orientation jumps between consecutive frames.
    let jumps: Vec<Option<Hits>> = (0..NUM_SENSORS)
        .map(|k| {
            let mut h: Option<Hits> = None;
            let mut worst = 0.0f64;
            for t in (1..frames).filter(|&t| finite(t, k) && finite(t - 1, k)) {
                let d = geodesic_angle(&mat(t - 1, k), &mat(t, k)).to_degrees();
                if d > JUMP_DEG {
                    worst = worst.max(d);
                    h.get_or_insert(Hits {
                        count: 0,
                        first: t,
                        detail: String::new(),
                    })
                    .count += 1;
                }
            }
            if let Some(e) = h.as_mut() {
                e.detail = format!("up to {worst:.0}°");
            }
            h
        })
        .collect();
    match hits_msg(
        &format!("orientation jumps above {JUMP_DEG}° between frames"),
        &jumps,
        frames,
    ) {
        Some(m) => push(
            "jumps",
            Level::Warning,
            format!("{m}: a quaternion order or frame flip, swapped sensors, or lost frames?"),
        ),
        None => push(
            "jumps",
            Level::Ok,
            format!("no orientation jumps above {JUMP_DEG}° between frames"),
        ),
    }

    Report {
        frames,
        fps,
        findings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::recording::{ACC_FILE, ORI_FILE};
    use aagc_body::Vec3;
    use aagc_body::rotation::axis_angle_to_matrix;
    use ndarray::{Array3, Array4};

    /// A clean recording: every sensor turning and accelerating a little, gravity removed.
    fn clean(frames: usize) -> (Array4<f64>, Array3<f64>) {
        let mut ori = Array4::<f64>::zeros((frames, 6, 3, 3));
        let mut acc = Array3::<f64>::zeros((frames, 6, 3));
        for t in 0..frames {
            for k in 0..6 {
                let s = t as f64 / 60.0;
                let r = axis_angle_to_matrix(Vec3::new(0.3, 1.0, 0.2) * (s + k as f64).sin());
                for i in 0..3 {
                    for j in 0..3 {
                        ori[[t, k, i, j]] = r[(i, j)];
                    }
                    acc[[t, k, i]] = 4.0 * (3.0 * s + (i + k) as f64).sin();
                }
            }
        }
        (ori, acc)
    }

    fn write(dir: &Path, ori: &Array4<f64>, acc: &Array3<f64>) {
        ndarray_npy::write_npy(dir.join(ORI_FILE), ori).unwrap();
        ndarray_npy::write_npy(dir.join(ACC_FILE), acc).unwrap();
    }

    fn level(r: &Report, check: &str) -> (Level, String) {
        let f = r.findings.iter().find(|f| f.check == check).unwrap();
        (f.level, f.msg.clone())
    }

    #[test]
    fn a_clean_recording_passes_and_each_fault_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let (ori, acc) = clean(120);
        write(dir.path(), &ori, &acc);
        let r = check_dir(dir.path(), 60.0).unwrap();
        assert_eq!(r.worst(), Level::Ok, "{r:#?}");
        assert_eq!(r.findings.len(), 8);

        // Gravity left in on every sensor.
        let mut g = acc.clone();
        g.slice_mut(ndarray::s![.., .., 1])
            .mapv_inplace(|v| v + 9.81);
        write(dir.path(), &ori, &g);
        let r = check_dir(dir.path(), 60.0).unwrap();
        let (l, m) = level(&r, "gravity");
        assert!(
            l == Level::Problem && m.contains("sensor 5 (pelvis)"),
            "{m}"
        );

        // g units with gravity.
        let gu = g.mapv(|v| v / 9.81 * 0.1 + 0.0);
        let mut gu = gu;
        gu.slice_mut(ndarray::s![.., .., 1])
            .mapv_inplace(|v| v + 0.9);
        write(dir.path(), &ori, &gu);
        let (l, m) = level(&check_dir(dir.path(), 60.0).unwrap(), "units");
        assert!(l == Level::Problem && m.contains("look like g"), "{m}");

        // Small accelerations while turning.
        write(dir.path(), &ori, &acc.mapv(|v| v / 9.81));
        let (l, m) = level(&check_dir(dir.path(), 60.0).unwrap(), "units");
        assert!(l == Level::Warning && m.contains("in g?"), "{m}");

        // A NaN, a scaled matrix, a reflection, a repeated reading, a jump, a still sensor.
        let mut o = ori.clone();
        let mut a = acc.clone();
        a[[7, 2, 0]] = f64::NAN;
        o[[9, 3, 0, 0]] *= 1.1;
        o[[10, 4, 0, 0]] = -o[[10, 4, 0, 0]];
        o[[10, 4, 0, 1]] = -o[[10, 4, 0, 1]];
        o[[10, 4, 0, 2]] = -o[[10, 4, 0, 2]];
        for t in 20..23 {
            for i in 0..3 {
                a[[t, 1, i]] = a[[19, 1, i]];
                for j in 0..3 {
                    o[[t, 1, i, j]] = o[[19, 1, i, j]];
                }
            }
        }
        let flip = axis_angle_to_matrix(Vec3::new(0.0, 0.0, 2.0));
        for t in 60..120 {
            let r = Mat3::from_fn(|i, j| o[[t, 0, i, j]]) * flip;
            for i in 0..3 {
                for j in 0..3 {
                    o[[t, 0, i, j]] = r[(i, j)];
                }
            }
        }
        for t in 0..120 {
            for i in 0..3 {
                a[[t, 5, i]] = 0.01;
                for j in 0..3 {
                    o[[t, 5, i, j]] = if i == j { 1.0 } else { 0.0 };
                }
            }
        }
        write(dir.path(), &o, &a);
        let r = check_dir(dir.path(), 100.0).unwrap();
        let (l, m) = level(&r, "values");
        assert!(
            l == Level::Problem && m.contains("sensor 2 (left_shank): 1 of 120 frames, first 7"),
            "{m}"
        );
        let (l, m) = level(&r, "rotations");
        assert!(
            l == Level::Problem && m.contains("sensor 3") && m.contains("first 9"),
            "{m}"
        );
        assert!(m.contains("sensor 4") && m.contains("reflection"), "{m}");
        let (l, m) = level(&r, "repeats");
        assert!(
            l == Level::Warning && m.contains("sensor 1") && m.contains("longest run 3"),
            "{m}"
        );
        assert!(
            !m.contains("sensor 5"),
            "a sensor repeating throughout is `still`: {m}"
        );
        let (l, m) = level(&r, "jumps");
        assert!(
            l == Level::Warning && m.contains("sensor 0") && m.contains("first 60"),
            "{m}"
        );
        let (l, m) = level(&r, "still");
        assert!(
            l == Level::Warning && m.contains("sensor 5 (pelvis)"),
            "{m}"
        );
        let (l, m) = level(&r, "rate");
        assert!(
            l == Level::Problem && m.contains("declared 100.0 Hz"),
            "{m}"
        );
        assert_eq!(r.worst(), Level::Problem);
    }

    #[test]
    fn the_transpose_example_is_clean() {
        let Some(data) = crate::test_data::shared_data() else {
            return;
        };
        let r = check_dir(&data.join("imu/transpose_example"), 60.0).unwrap();
        for f in &r.findings {
            println!("{:8} {:10} {}", f.level.word(), f.check, f.msg);
        }
        assert_eq!(r.frames, 1760);
        assert!(r.worst() <= Level::Warning, "{r:#?}");
        assert!(
            r.findings
                .iter()
                .filter(|f| ["values", "rotations", "gravity", "units", "rate"].contains(&f.check))
                .all(|f| f.level == Level::Ok),
            "{r:#?}"
        );
    }

    /// `clean(frames)` as CSV with declared columns (quaternions for the arms, matrices for
    /// the rest) and a time column `t_k`.
    fn write_csv(path: &Path, ori: &Array4<f64>, acc: &Array3<f64>, times: &[f64]) {
        let mut header = vec!["time".to_string()];
        for (k, name) in SENSOR_NAMES.iter().enumerate() {
            if k < 2 {
                header.extend(["qw", "qx", "qy", "qz"].map(|c| format!("{name}_{c}")));
            } else {
                header.extend((0..9).map(|e| format!("{name}_r{}{}", e / 3, e % 3)));
            }
            header.extend(["ax", "ay", "az"].map(|c| format!("{name}_{c}")));
        }
        let mut text = header.join(",") + "\n";
        for (t, &time) in times.iter().enumerate() {
            let mut row = vec![format!("{time}")];
            for k in 0..6 {
                let r = Mat3::from_fn(|i, j| ori[[t, k, i, j]]);
                if k < 2 {
                    let q = aagc_body::rotation::matrix_to_quat_wxyz(&r);
                    row.extend(q.iter().map(|v| format!("{v}")));
                } else {
                    row.extend(r.transpose().iter().map(|v| format!("{v}")));
                }
                row.extend((0..3).map(|i| format!("{}", acc[[t, k, i]])));
            }
            text += &(row.join(",") + "\n");
        }
        std::fs::write(path, text).unwrap();
    }

    #[test]
    fn a_csv_recording_with_times_is_checked_and_its_gaps_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.csv");
        let (ori, acc) = clean(240);
        let times: Vec<f64> = (0..240).map(|t| 5.0 + t as f64 / 60.0).collect();
        write_csv(&path, &ori, &acc, &times);
        let r = check_csv(&path, 60.0).unwrap();
        assert_eq!(r.frames, 240);
        assert_eq!(r.worst(), Level::Ok, "{r:#?}");
        assert!(level(&r, "timestamps").1.contains("no gaps"));
        // The same data as npy gives the same findings on the checks both have.
        write(dir.path(), &ori, &acc);
        let npy = check_dir(dir.path(), 60.0).unwrap();
        for f in &npy.findings {
            assert_eq!(level(&r, f.check).0, f.level, "{}", f.check);
        }
        // A 100 ms hole, then 100 Hz timestamps.
        let mut holed = times.clone();
        for t in holed.iter_mut().skip(100) {
            *t += 0.1;
        }
        write_csv(&path, &ori, &acc, &holed);
        let (l, m) = level(&check_csv(&path, 60.0).unwrap(), "timestamps");
        assert!(
            l == Level::Warning && m.contains("1 gap(s)") && m.contains("row 100"),
            "{m}"
        );
        let fast: Vec<f64> = (0..240).map(|t| t as f64 / 100.0).collect();
        write_csv(&path, &ori, &acc, &fast);
        let (l, m) = level(&check_csv(&path, 60.0).unwrap(), "rate");
        assert!(
            l == Level::Problem && m.contains("measured 100.0 Hz"),
            "{m}"
        );
        let mut back = times.clone();
        back[50] = back[49];
        write_csv(&path, &ori, &acc, &back);
        let (l, m) = level(&check_csv(&path, 60.0).unwrap(), "timestamps");
        assert!(l == Level::Problem && m.contains("row 50"), "{m}");
        // A missing column and a bad cell are named.
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replacen("head_az", "head_zz", 1)).unwrap();
        let e = check_csv(&path, 60.0).unwrap_err().to_string();
        assert!(
            e.contains("no column `head_az`") && e.contains("log.csv"),
            "{e}"
        );
        std::fs::write(&path, text.replacen("\n5,", "\nfive,", 1)).unwrap();
        let e = check_csv(&path, 60.0).unwrap_err().to_string();
        assert!(
            e.contains("line 2, column `time`: `five` is not a number"),
            "{e}"
        );
    }
}
