//! The soak test (`aagc bench --soak MINUTES`): several sessions of one model streamed for a
//! long time, as a game keeps avatars running, with resets and calibrations, to show that
//! nothing grows or drifts.
//!
//! Each round, every session is reset, given (odd rounds) or relieved of (even rounds) a fixed
//! calibration, and fed the same clip frame by frame, then flushed. Measured per interval:
//! the resident set (VmRSS), the push latency percentiles, and whether every round's poses
//! were **bitwise** equal to that session's first round in the same calibration mode (a
//! reset must restore the state exactly; any leak of state between streams breaks it).

use std::path::PathBuf;
use std::time::Instant;

use aagc_body::rotation::axis_angle_to_matrix;
use aagc_body::sensors::NUM_SENSORS;
use aagc_body::{Mat3, Vec3};
use aagc_runtime::calibration::{Calibration, CalibrationOptions};
use aagc_runtime::{Model, PoseFrame, Session};
use serde_json::{Value, json};

use super::harness::{percentile, rss_mb};
use crate::error::{EvalError, Result};

/// What a soak run does.
#[derive(Clone, Debug, PartialEq)]
pub struct SoakOptions {
    /// How long to stream, minutes.
    pub minutes: f64,
    /// The model (default: the shipped `models/aagc-medium.onnx`, else an untrained `small`).
    pub model: Option<PathBuf>,
    /// Sessions streamed side by side (avatars).
    pub sessions: usize,
    /// Lookahead of every session, frames.
    pub lookahead: usize,
    /// Frames of the clip each session streams per round.
    pub clip_frames: usize,
    /// Seconds between two report lines.
    pub interval_s: f64,
}

impl Default for SoakOptions {
    fn default() -> Self {
        SoakOptions {
            minutes: 60.0,
            model: None,
            sessions: 4,
            lookahead: 5,
            clip_frames: 600,
            interval_s: 60.0,
        }
    }
}

/// One interval of a soak run.
#[derive(Clone, Debug, PartialEq)]
pub struct SoakSample {
    /// Seconds since the start, at the end of the interval.
    pub t_s: f64,
    /// Pushes in the interval.
    pub pushes: usize,
    /// Resident set at the end of the interval, MB (NaN without `/proc`).
    pub rss_mb: f64,
    /// Push latency median, 99th percentile and maximum in the interval, ms.
    pub p50_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// Maximum, ms.
    pub max_ms: f64,
    /// Rounds finished in the interval, and how many of them repeated their reference
    /// bitwise.
    pub rounds: usize,
    /// Rounds whose poses equalled the session's reference bit for bit.
    pub identical_rounds: usize,
}

impl std::fmt::Display for SoakSample {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:>7.0} s  {:>8} pushes  RSS {:>7.1} MB  push p50 {:.3} / p99 {:.3} / max {:.3} ms  \
             {}/{} rounds bitwise identical",
            self.t_s,
            self.pushes,
            self.rss_mb,
            self.p50_ms,
            self.p99_ms,
            self.max_ms,
            self.identical_rounds,
            self.rounds
        )
    }
}

/// A soak run's result.
#[derive(Clone, Debug)]
pub struct SoakReport {
    /// The model streamed.
    pub model: String,
    /// One sample per interval.
    pub samples: Vec<SoakSample>,
    /// Rounds in all, and rounds that differed from their reference.
    pub rounds: usize,
    /// Rounds that differed.
    pub mismatched_rounds: usize,
    /// RSS of the first and the last sample, MB.
    pub rss_first_last_mb: (f64, f64),
    /// Every figure as JSON.
    pub json: Value,
}

/// The bits of a session's poses: what "bitwise identical" compares.
fn pose_bits(poses: &[PoseFrame]) -> Vec<u64> {
    let mut bits = Vec::with_capacity(poses.len() * 24 * 12);
    for p in poses {
        bits.push(p.frame);
        for j in 0..24 {
            bits.extend(p.global[j].iter().map(|v| v.to_bits()));
            bits.extend(p.positions[j].iter().map(|v| v.to_bits()));
        }
    }
    bits
}

/// The calibration of odd rounds: a heading of 30° about +Y and small sensor-to-bone turns.
fn soak_calibration() -> Result<Calibration> {
    let r_mi = axis_angle_to_matrix(Vec3::new(0.0, 30f64.to_radians(), 0.0));
    let r_sb: [Mat3; NUM_SENSORS] =
        std::array::from_fn(|k| axis_angle_to_matrix(Vec3::new(0.05 * k as f64, 0.0, 0.02)));
    Calibration::from_parts(
        r_mi,
        r_sb,
        [Vec3::zeros(); NUM_SENSORS],
        &CalibrationOptions::default(),
    )
    .map_err(EvalError::from)
}

/// Streams per [`SoakOptions`]; calls `progress` with each interval's sample.
pub fn soak(
    options: &SoakOptions,
    model: &Model,
    model_name: &str,
    progress: &mut dyn FnMut(&SoakSample),
) -> Result<SoakReport> {
    if !(options.minutes.is_finite() && options.minutes > 0.0) {
        return Err(EvalError::Options(format!(
            "--soak takes a positive number of minutes, got {}",
            options.minutes
        )));
    }
    if options.sessions == 0 || options.clip_frames <= options.lookahead {
        return Err(EvalError::Options(format!(
            "soak: {} sessions of {} frames with lookahead {}: need ≥ 1 session and more \
             frames than the lookahead",
            options.sessions, options.clip_frames, options.lookahead
        )));
    }
    let imu = super::suites::sensor_stream(options.clip_frames);
    let frames: Vec<_> = (0..options.clip_frames)
        .map(|t| (imu.ori[t], imu.acc[t]))
        .collect();
    let calibration = soak_calibration()?;
    let mut sessions: Vec<Session> = (0..options.sessions)
        .map(|_| Session::new(model, options.lookahead))
        .collect::<std::result::Result<_, _>>()?;
    // Reference bits per session and calibration mode (index 0 plain, 1 calibrated).
    let mut reference: Vec<[Option<Vec<u64>>; 2]> = vec![[None, None]; options.sessions];
    let started = Instant::now();
    let end_s = options.minutes * 60.0;
    let mut samples = Vec::new();
    let mut latencies: Vec<f64> = Vec::new();
    let (mut rounds, mut mismatched) = (0usize, 0usize);
    let (mut interval_rounds, mut interval_identical) = (0usize, 0usize);
    let mut next_report = options.interval_s.min(end_s);
    let mut round = 0usize;
    loop {
        let mode = round % 2;
        for (k, session) in sessions.iter_mut().enumerate() {
            session.reset();
            session.set_calibration((mode == 1).then(|| calibration.clone()))?;
            let mut poses = Vec::with_capacity(frames.len());
            for (ori, acc) in &frames {
                let t0 = Instant::now();
                let out = session.push(ori, acc)?;
                latencies.push(t0.elapsed().as_secs_f64() * 1e3);
                poses.extend(out);
            }
            poses.extend(session.flush()?);
            let bits = pose_bits(&poses);
            let same = match &reference[k][mode] {
                None => {
                    reference[k][mode] = Some(bits);
                    true
                }
                Some(r) => *r == bits,
            };
            rounds += 1;
            interval_rounds += 1;
            if same {
                interval_identical += 1;
            } else {
                mismatched += 1;
            }
        }
        round += 1;
        let t = started.elapsed().as_secs_f64();
        if t >= next_report || t >= end_s {
            latencies.sort_by(f64::total_cmp);
            let sample = SoakSample {
                t_s: t,
                pushes: latencies.len(),
                rss_mb: rss_mb(),
                p50_ms: percentile(&latencies, 0.5),
                p99_ms: percentile(&latencies, 0.99),
                max_ms: latencies.last().copied().unwrap_or(f64::NAN),
                rounds: interval_rounds,
                identical_rounds: interval_identical,
            };
            progress(&sample);
            samples.push(sample);
            latencies.clear();
            interval_rounds = 0;
            interval_identical = 0;
            next_report += options.interval_s;
        }
        if t >= end_s {
            break;
        }
    }
    let first = samples.first().map_or(f64::NAN, |s| s.rss_mb);
    let last = samples.last().map_or(f64::NAN, |s| s.rss_mb);
    let json = json!({
        "model": model_name,
        "minutes": options.minutes,
        "sessions": options.sessions,
        "lookahead": options.lookahead,
        "clip_frames": options.clip_frames,
        "rounds": rounds,
        "mismatched_rounds": mismatched,
        "samples": samples.iter().map(|s| json!({
            "t_s": s.t_s, "pushes": s.pushes, "rss_mb": s.rss_mb, "p50_ms": s.p50_ms,
            "p99_ms": s.p99_ms, "max_ms": s.max_ms, "rounds": s.rounds,
            "identical_rounds": s.identical_rounds,
        })).collect::<Vec<_>>(),
    });
    Ok(SoakReport {
        model: model_name.to_string(),
        samples,
        rounds,
        mismatched_rounds: mismatched,
        rss_first_last_mb: (first, last),
        json,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_model::{ModelConfig, Params};
    use aagc_onnx::ModelMetadata;
    use aagc_runtime::LoadOptions;
    use std::path::Path;

    fn small() -> Model {
        let config = ModelConfig::preset("small").unwrap();
        let params = Params::<f32>::init(&config, 3).unwrap();
        let meta = ModelMetadata::new(config, json!({}));
        let proto = aagc_onnx::export::export(&params, &meta).unwrap();
        Model::from_proto(&proto, Path::new("mem.onnx"), LoadOptions::default()).unwrap()
    }

    #[test]
    fn a_short_soak_repeats_every_round_bitwise_and_reports_each_interval() {
        let options = SoakOptions {
            minutes: 0.5 / 60.0,
            sessions: 2,
            lookahead: 3,
            clip_frames: 40,
            interval_s: 0.1,
            ..SoakOptions::default()
        };
        let mut seen = 0;
        let r = soak(&options, &small(), "small", &mut |_| seen += 1).unwrap();
        assert!(r.rounds >= 4, "{} rounds", r.rounds);
        assert_eq!(r.mismatched_rounds, 0);
        assert_eq!(seen, r.samples.len());
        assert!(
            r.samples
                .iter()
                .all(|s| s.p99_ms >= s.p50_ms && s.max_ms >= s.p99_ms)
        );
    }

    #[test]
    fn pose_bits_tell_a_continued_stream_from_a_reset_one() {
        // The comparison itself: different poses give different bits.
        let model = small();
        let imu = crate::bench::suites::sensor_stream(20);
        let mut s = Session::new(&model, 0).unwrap();
        let run = |s: &mut Session| {
            let mut p = Vec::new();
            for t in 0..20 {
                p.extend(s.push(&imu.ori[t], &imu.acc[t]).unwrap());
            }
            pose_bits(&p)
        };
        let a = run(&mut s);
        // No reset: the second stream starts from the first one's state.
        let b = run(&mut s);
        assert_ne!(a, b);
        s.reset();
        assert_eq!(run(&mut s), a);
    }
}
