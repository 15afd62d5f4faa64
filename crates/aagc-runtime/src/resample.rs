//! Timestamped sensor samples at any rate (100, 120, 400 Hz, a jittery BLE stream with dropped
//! packets) onto the model's frame grid (60 Hz): what [`crate::Session::push_at`] runs.
//!
//! # Policy
//! - **Grid.** The first sample is frame 0 at its timestamp `t_a`; frame `k` is at
//!   `t_a + k / fps`. Each sample emits the grid frames after the previous sample up to its own
//!   time (within [`TIME_TOL`]), so a frame is emitted as soon as the sample after it arrives
//!   (at most one sample interval of extra latency).
//! - **Interpolation.** A grid frame between two samples is interpolated: each sensor's
//!   orientation by slerp (shorter arc), its acceleration linearly. A grid frame on a sample's
//!   time (within [`TIME_TOL`]) copies the sample bit for bit, so a 60 Hz stream with exact
//!   timestamps gives exactly what untimed pushes give, and 120 Hz keeps every second sample.
//! - **Duplicates.** A sample at the previous sample's time (within [`TIME_TOL`]) is ignored
//!   (repeated BLE packets).
//! - **Out of order.** A sample before the previous one is refused with an error naming both
//!   times; the resampler is unchanged (drop it and go on).
//! - **Gaps.** A gap up to `max_gap` seconds ([`DEFAULT_MAX_GAP`], 0.25 s) is bridged by
//!   interpolation: dropped packets cost nothing but smoothness. A longer gap ends the stream
//!   and starts a new one at the sample, which becomes a grid frame itself (the grid is
//!   re-anchored there); its frame index continues the old count (the frames of the gap are
//!   skipped, so frame indices still measure time). The session then emits the old stream's
//!   pending poses first, as a flush would, and restarts the network's state: nothing is lost,
//!   and no pose is invented for a time without data.

use aagc_body::rotation::slerp;
use aagc_body::sensors::NUM_SENSORS;
use aagc_body::{Mat3, Vec3};

use crate::error::{Result, RuntimeError};

/// One sample of six sensors: rotations, then accelerations (re-exported as
/// `crate::session::SensorFrame`, the frame `Session::push` takes).
pub type SensorFrame = ([Mat3; NUM_SENSORS], [Vec3; NUM_SENSORS]);

/// Gap between samples, seconds, beyond which the stream restarts (module doc).
pub const DEFAULT_MAX_GAP: f64 = 0.25;
/// Largest `max_gap` a session takes, seconds (interpolating across longer gaps would invent
/// motion).
pub const MAX_MAX_GAP: f64 = 2.0;
/// Two times closer than this (seconds) are the same time: a sample on a grid frame, a
/// duplicate sample.
pub const TIME_TOL: f64 = 1e-6;

/// The grid frames one sample produced.
#[derive(Clone, Debug, PartialEq)]
pub struct Resampled {
    /// A gap longer than `max_gap` preceded the sample: the stream restarts at `first`.
    pub restart: bool,
    /// Index of the first frame of `frames` on the grid (frames are consecutive).
    pub first: u64,
    /// The grid frames, in order (empty for a duplicate, or a sample before the next frame).
    pub frames: Vec<SensorFrame>,
}

/// The resampler's state: the grid and the last sample (module doc).
#[derive(Clone, Debug)]
pub struct Resampler {
    fps: f64,
    /// Grid anchor: frame `anchor_frame` is at `anchor_time`.
    anchor_time: f64,
    anchor_frame: u64,
    /// The next grid frame to emit.
    next: u64,
    /// The last sample taken, with its time.
    last: Option<(f64, SensorFrame)>,
}

impl Resampler {
    /// A resampler onto a grid of `fps` frames per second.
    pub fn new(fps: f64) -> Self {
        Resampler {
            fps,
            anchor_time: 0.0,
            anchor_frame: 0,
            next: 0,
            last: None,
        }
    }

    /// The time of grid frame `k`, seconds.
    pub fn frame_time(&self, k: u64) -> f64 {
        self.anchor_time + (k as f64 - self.anchor_frame as f64) / self.fps
    }

    /// The most grid frames one sample can produce with gaps up to `max_gap` seconds.
    pub fn max_frames_per_sample(fps: f64, max_gap: f64) -> usize {
        (max_gap * fps + 1e-9).floor() as usize + 1
    }

    /// Checks a `max_gap` value: finite, at least two frame intervals, at most
    /// [`MAX_MAX_GAP`].
    ///
    /// # Errors
    /// [`RuntimeError::Input`] naming `max_gap`.
    pub fn check_max_gap(fps: f64, max_gap: f64) -> Result<()> {
        let min = 2.0 / fps;
        if !(max_gap.is_finite() && (min..=MAX_MAX_GAP).contains(&max_gap)) {
            return Err(RuntimeError::input(
                "max_gap",
                format!(
                    "{max_gap} s: must be from {min:.4} s (two frames at {fps} Hz) to {MAX_MAX_GAP} s"
                ),
            ));
        }
        Ok(())
    }

    /// Takes the sample `frame` at time `t` (seconds, any origin) and returns the grid frames
    /// it completes (module doc).
    ///
    /// # Errors
    /// A non-finite `t`, or `t` before the previous sample's time; the resampler is unchanged.
    pub fn push(&mut self, t: f64, frame: &SensorFrame, max_gap: f64) -> Result<Resampled> {
        if !t.is_finite() {
            return Err(RuntimeError::input("timestamp", format!("{t}: not finite")));
        }
        let Some((t_prev, prev)) = &self.last else {
            self.anchor_time = t;
            self.anchor_frame = 0;
            self.next = 1;
            self.last = Some((t, *frame));
            return Ok(Resampled {
                restart: false,
                first: 0,
                frames: vec![*frame],
            });
        };
        let t_prev = *t_prev;
        let dt = t - t_prev;
        if dt.abs() <= TIME_TOL {
            return Ok(Resampled {
                restart: false,
                first: self.next,
                frames: Vec::new(),
            });
        }
        if dt < 0.0 {
            return Err(RuntimeError::input(
                "timestamp",
                format!(
                    "{t} s is before the previous sample's {t_prev} s: samples must come in \
                     time order (this one is dropped)"
                ),
            ));
        }
        if dt > max_gap {
            // The first grid frame after the gap, anchored at the sample.
            let ahead = ((t - self.anchor_time) * self.fps - TIME_TOL * self.fps).ceil();
            let k = (self.anchor_frame + ahead.max(0.0) as u64).max(self.next);
            self.anchor_time = t;
            self.anchor_frame = k;
            self.next = k + 1;
            self.last = Some((t, *frame));
            return Ok(Resampled {
                restart: true,
                first: k,
                frames: vec![*frame],
            });
        }
        let first = self.next;
        let mut frames = Vec::new();
        loop {
            let g = self.frame_time(self.next);
            if g > t + TIME_TOL {
                break;
            }
            let w = (g - t_prev) / dt;
            frames.push(if (g - t).abs() <= TIME_TOL {
                *frame
            } else if (g - t_prev).abs() <= TIME_TOL {
                *prev
            } else {
                interpolate(prev, frame, w.clamp(0.0, 1.0))
            });
            self.next += 1;
        }
        self.last = Some((t, *frame));
        Ok(Resampled {
            restart: false,
            first,
            frames,
        })
    }
}

/// The frame a fraction `w` of the way from `a` to `b`: slerp per orientation, linear per
/// acceleration.
pub fn interpolate(a: &SensorFrame, b: &SensorFrame, w: f64) -> SensorFrame {
    let ori = std::array::from_fn(|k| slerp(&a.0[k], &b.0[k], w));
    let acc = std::array::from_fn(|k| a.1[k] * (1.0 - w) + b.1[k] * w);
    debug_assert_eq!(a.0.len(), NUM_SENSORS);
    (ori, acc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::{Axis, axis_rotation, geodesic_angle};

    /// A frame whose sensors are rotated by `angle` radians about Y and accelerate by `angle`.
    fn frame(angle: f64) -> SensorFrame {
        let r: Mat3 = axis_rotation(Axis::Y, angle);
        (
            [r; NUM_SENSORS],
            [Vec3::new(angle, 0.0, -angle); NUM_SENSORS],
        )
    }

    fn angle_of(f: &SensorFrame) -> f64 {
        f.1[0].x
    }

    #[test]
    fn sixty_hz_exact_timestamps_copy_every_sample() {
        let mut r = Resampler::new(60.0);
        for i in 0..100u64 {
            let f = frame(i as f64 * 0.01);
            let out = r.push(10.0 + i as f64 / 60.0, &f, DEFAULT_MAX_GAP).unwrap();
            assert_eq!(out.first, i);
            assert!(!out.restart);
            assert_eq!(out.frames, vec![f], "sample {i}");
        }
    }

    #[test]
    fn one_twenty_hz_keeps_every_second_sample_bit_for_bit() {
        let mut r = Resampler::new(60.0);
        let mut got = Vec::new();
        for i in 0..41u64 {
            let f = frame(i as f64 * 0.01);
            got.extend(
                r.push(i as f64 / 120.0, &f, DEFAULT_MAX_GAP)
                    .unwrap()
                    .frames,
            );
        }
        let want: Vec<_> = (0..21u64).map(|k| frame(2.0 * k as f64 * 0.01)).collect();
        assert_eq!(got, want);
    }

    #[test]
    fn hundred_hz_interpolates_between_the_neighbours() {
        let mut r = Resampler::new(60.0);
        let mut got = Vec::new();
        // A rotation linear in time: slerp between samples is exact.
        for i in 0..101u64 {
            let t = i as f64 / 100.0;
            got.extend(r.push(t, &frame(t), DEFAULT_MAX_GAP).unwrap().frames);
        }
        assert_eq!(got.len(), 61);
        for (k, f) in got.iter().enumerate() {
            let t = k as f64 / 60.0;
            let want = frame(t);
            assert!(geodesic_angle(&f.0[3], &want.0[3]) < 1e-8, "frame {k}");
            assert!((angle_of(f) - t).abs() < 1e-12, "frame {k}");
        }
    }

    #[test]
    fn duplicates_are_ignored_and_going_back_is_refused_without_a_change() {
        let mut r = Resampler::new(60.0);
        r.push(0.0, &frame(0.0), DEFAULT_MAX_GAP).unwrap();
        let dup = r.push(0.0, &frame(5.0), DEFAULT_MAX_GAP).unwrap();
        assert!(dup.frames.is_empty());
        let back = r.push(-0.01, &frame(0.0), DEFAULT_MAX_GAP).unwrap_err();
        assert!(
            back.to_string().contains("before the previous sample"),
            "{back}"
        );
        let nan = r.push(f64::NAN, &frame(0.0), DEFAULT_MAX_GAP).unwrap_err();
        assert!(nan.to_string().contains("timestamp"), "{nan}");
        // Unchanged: the next sample interpolates from the first one.
        let out = r.push(1.0 / 60.0, &frame(1.0), DEFAULT_MAX_GAP).unwrap();
        assert_eq!(out.first, 1);
        assert_eq!(out.frames, vec![frame(1.0)]);
    }

    #[test]
    fn a_dropped_packet_is_bridged_and_a_long_gap_restarts_on_the_grid_count() {
        let mut r = Resampler::new(60.0);
        r.push(0.0, &frame(0.0), DEFAULT_MAX_GAP).unwrap();
        // 0.1 s later (5 frames missing): frames 1..=6 interpolated.
        let out = r.push(0.1, &frame(0.1), DEFAULT_MAX_GAP).unwrap();
        assert_eq!((out.first, out.frames.len(), out.restart), (1, 6, false));
        assert!((angle_of(&out.frames[0]) - 1.0 / 60.0).abs() < 1e-12);
        // 1 s later: a restart at the first grid frame after the gap, anchored there.
        let out = r.push(1.1, &frame(1.1), DEFAULT_MAX_GAP).unwrap();
        assert!(out.restart);
        assert_eq!(out.first, 66);
        assert_eq!(out.frames, vec![frame(1.1)]);
        let out = r
            .push(1.1 + 1.0 / 60.0, &frame(2.0), DEFAULT_MAX_GAP)
            .unwrap();
        assert_eq!((out.first, out.frames.len()), (67, 1));
    }

    #[test]
    fn the_frame_bound_holds_at_the_largest_gap() {
        let fps = 60.0;
        let bound = Resampler::max_frames_per_sample(fps, DEFAULT_MAX_GAP);
        let mut r = Resampler::new(fps);
        r.push(0.0, &frame(0.0), DEFAULT_MAX_GAP).unwrap();
        let out = r
            .push(DEFAULT_MAX_GAP, &frame(0.0), DEFAULT_MAX_GAP)
            .unwrap();
        assert!(!out.restart);
        assert_eq!(out.frames.len(), 15);
        assert!(out.frames.len() <= bound);
        assert!(Resampler::check_max_gap(fps, 0.01).is_err());
        assert!(Resampler::check_max_gap(fps, f64::NAN).is_err());
        assert!(Resampler::check_max_gap(fps, 0.25).is_ok());
    }

    /// The bound the C ABI sizes its buffer by holds for random rates, jitter, gaps up to the
    /// limit and any max gap.
    #[test]
    fn no_sample_produces_more_frames_than_the_bound() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..40 {
            let max_gap = rng.random_range(2.0 / 60.0..=MAX_MAX_GAP);
            let bound = Resampler::max_frames_per_sample(60.0, max_gap);
            let mut r = Resampler::new(60.0);
            let mut t = rng.random_range(-100.0..100.0);
            for _ in 0..100 {
                let out = r.push(t, &frame(0.0), max_gap).unwrap();
                assert!(out.frames.len() <= bound, "{} > {bound}", out.frames.len());
                t += match rng.random_range(0..4) {
                    0 => max_gap,
                    1 => rng.random_range(0.0..max_gap),
                    2 => 1.0 / rng.random_range(20.0..400.0),
                    _ => rng.random_range(0.0..3.0),
                };
            }
        }
    }
}
