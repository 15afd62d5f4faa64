//! Training data in memory and batches of random windows.
//!
//! Decisions (where the paper is silent):
//! - **Random crops.** A batch holds `batch` windows of `window` frames. A sequence is drawn
//!   with probability proportional to its length (every frame equally likely), and a window
//!   start uniformly among the positions where the window fits. A sequence shorter than the
//!   window is used whole and **padded**; padding frames are masked out of the loss (the
//!   network's `SeqShape` lengths).
//! - **CDA** (contralateral augmentation, on by default): each window is mirrored with
//!   probability ½ (`aagc_body::mirror::{mirror_input, mirror_target}`), which in expectation
//!   trains on every sequence and its mirror image equally. Validation is not mirrored.
//! - **Sensor errors** ([`BatchSpec::perturb`]): each window's sensor data (the shard's
//!   `imu_ori`, `imu_acc`) goes through the real-sensor error model of
//!   [`aagc_data::perturb`] with its standard deviations scaled by a factor drawn uniformly
//!   from `[0, PERTURB_MAX_SCALE]` (so the network sees clean windows, real-looking ones and
//!   worse), and the input is computed from it again (`network_input`), before mirroring. The
//!   target is unchanged: the body did not move differently.

use aagc_body::imu::Imu;
use aagc_body::mirror::{mirror_input, mirror_target};
use aagc_body::normalize::{INPUT_FEATURES, OUTPUT_FEATURES, network_input};
use aagc_data::perturb::{SensorNoise, perturb};
use aagc_data::pipeline::shard::Dataset;
use aagc_model::reference::SeqShape;
use rand::Rng;
use std::path::Path;

/// Largest factor on the sensor-error model's standard deviations a training window gets
/// ([`BatchSpec::perturb`]; drawn uniformly from `[0, PERTURB_MAX_SCALE]`).
pub const PERTURB_MAX_SCALE: f64 = 1.5;

const NODES: usize = aagc_body::graph::NUM_NODES;
const X_FRAME: usize = NODES * INPUT_FEATURES;
const Y_FRAME: usize = NODES * OUTPUT_FEATURES;

/// One prepared sequence: network input and target.
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    /// Name (dataset folder and manifest name).
    pub name: String,
    /// Frames T.
    pub frames: usize,
    /// Input `[T, 15, 12]`.
    pub x: Vec<f32>,
    /// Target `[T, 15, 9]`.
    pub y: Vec<f32>,
    /// The sensor data `x` was made from (world frame), for sensor-error augmentation; `None`
    /// for sequences given as tensors only.
    pub imu: Option<Imu>,
}

/// Every sequence of the datasets in `dirs` (written by `aagc prepare` / `aagc synth`).
pub fn load_sequences(dirs: &[impl AsRef<Path>]) -> aagc_data::Result<Vec<Sequence>> {
    let mut out = Vec::new();
    for dir in dirs {
        let dir = dir.as_ref();
        let ds = Dataset::open(dir)?;
        let label = dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        for (i, meta) in ds.manifest().sequences.iter().enumerate() {
            let d = ds.load(i)?;
            let imu = Some(d.to_imu());
            out.push(Sequence {
                name: format!("{label}/{}", meta.name),
                frames: d.frames,
                x: d.x,
                y: d.y,
                imu,
            });
        }
    }
    Ok(out)
}

/// Batch settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatchSpec {
    /// Windows per batch.
    pub batch: usize,
    /// Frames per window.
    pub window: usize,
    /// Mirror each window with probability ½.
    pub cda: bool,
    /// Real-sensor errors on each window (module doc), `None` = off.
    pub perturb: Option<SensorNoise>,
}

/// A batch: `x [B, T, 15, 12]`, `y [B, T, 15, 9]`, lengths, and where each window came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch {
    /// Input.
    pub x: Vec<f32>,
    /// Target.
    pub y: Vec<f32>,
    /// Batch size, padded length and valid lengths.
    pub shape: SeqShape,
    /// `(sequence index, start frame, mirrored)` per window.
    pub windows: Vec<(usize, usize, bool)>,
}

/// Draws a batch from `seqs` (non-empty, every sequence non-empty).
pub fn sample_batch(seqs: &[Sequence], spec: BatchSpec, rng: &mut impl Rng) -> Batch {
    let total: usize = seqs.iter().map(|s| s.frames).sum();
    let t_max = spec.window;
    let mut x = vec![0f32; spec.batch * t_max * X_FRAME];
    let mut y = vec![0f32; spec.batch * t_max * Y_FRAME];
    let mut lengths = Vec::with_capacity(spec.batch);
    let mut windows = Vec::with_capacity(spec.batch);
    for b in 0..spec.batch {
        let mut pick = rng.random_range(0..total);
        let si = seqs
            .iter()
            .position(|s| {
                if pick < s.frames {
                    true
                } else {
                    pick -= s.frames;
                    false
                }
            })
            .expect("pick < total");
        let s = &seqs[si];
        let len = s.frames.min(t_max);
        let start = if s.frames > t_max {
            rng.random_range(0..=s.frames - t_max)
        } else {
            0
        };
        let mirrored = spec.cda && rng.random::<bool>();
        let perturbed = match (&spec.perturb, &s.imu) {
            (Some(noise), Some(imu)) if !noise.is_none() => {
                let window = Imu {
                    fps: imu.fps,
                    ori: imu.ori[start..start + len].to_vec(),
                    acc: imu.acc[start..start + len].to_vec(),
                };
                let scale = rng.random_range(0.0..=PERTURB_MAX_SCALE);
                Some(network_input(&perturb(&window, &noise.scaled(scale), rng)))
            }
            _ => None,
        };
        let xs = match &perturbed {
            Some(x) => &x[..],
            None => &s.x[start * X_FRAME..(start + len) * X_FRAME],
        };
        let ys = &s.y[start * Y_FRAME..(start + len) * Y_FRAME];
        let (xw, yw) = if mirrored {
            (mirror_input(xs), mirror_target(ys))
        } else {
            (xs.to_vec(), ys.to_vec())
        };
        x[b * t_max * X_FRAME..b * t_max * X_FRAME + xw.len()].copy_from_slice(&xw);
        y[b * t_max * Y_FRAME..b * t_max * Y_FRAME + yw.len()].copy_from_slice(&yw);
        lengths.push(len);
        windows.push((si, start, mirrored));
    }
    Batch {
        x,
        y,
        shape: SeqShape {
            batch: spec.batch,
            frames: t_max,
            lengths,
        },
        windows,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn seq(name: &str, frames: usize, base: f32) -> Sequence {
        Sequence {
            name: name.into(),
            frames,
            x: (0..frames * X_FRAME).map(|i| base + i as f32).collect(),
            y: (0..frames * Y_FRAME).map(|i| base - i as f32).collect(),
            imu: None,
        }
    }

    #[test]
    fn windows_are_copied_from_their_source_and_short_ones_padded() {
        let seqs = vec![seq("long", 50, 0.0), seq("short", 5, 1e6)];
        let spec = BatchSpec {
            batch: 64,
            window: 10,
            cda: true,
            perturb: None,
        };
        let b = sample_batch(&seqs, spec, &mut ChaCha8Rng::seed_from_u64(3));
        let (mut saw_short, mut saw_mirror, mut saw_plain) = (false, false, false);
        for (k, &(si, start, mirrored)) in b.windows.iter().enumerate() {
            let s = &seqs[si];
            let len = b.shape.lengths[k];
            assert_eq!(len, s.frames.min(10));
            let xs = &s.x[start * X_FRAME..(start + len) * X_FRAME];
            let want = if mirrored {
                mirror_input(xs)
            } else {
                xs.to_vec()
            };
            let got = &b.x[k * 10 * X_FRAME..(k * 10 + len) * X_FRAME];
            assert_eq!(got, &want[..]);
            assert!(
                b.x[(k * 10 + len) * X_FRAME..(k + 1) * 10 * X_FRAME]
                    .iter()
                    .all(|v| *v == 0.0)
            );
            saw_short |= si == 1;
            saw_mirror |= mirrored;
            saw_plain |= !mirrored;
        }
        assert!(saw_short && saw_mirror && saw_plain);
    }

    #[test]
    fn sequences_are_drawn_in_proportion_to_their_length() {
        let seqs = vec![seq("a", 300, 0.0), seq("b", 100, 0.0)];
        let spec = BatchSpec {
            batch: 4000,
            window: 8,
            cda: false,
            perturb: None,
        };
        let b = sample_batch(&seqs, spec, &mut ChaCha8Rng::seed_from_u64(9));
        let share_a = b.windows.iter().filter(|w| w.0 == 0).count() as f64 / 4000.0;
        // Binomial standard deviation at n = 4000, p = 0.75 is 0.007: ±0.03 is over 4 sigma.
        assert!((share_a - 0.75).abs() < 0.03, "{share_a}");
        assert!(b.windows.iter().all(|w| !w.2), "no mirroring without CDA");
    }

    /// A smooth sensor stream and the sequence made from it (`x` from its IMU data).
    fn imu_seq(frames: usize) -> Sequence {
        use aagc_body::Vec3;
        use aagc_body::rotation::axis_angle_to_matrix;
        let (ori, acc) = (0..frames)
            .map(|t| {
                let s = t as f64 / 60.0;
                let ori = std::array::from_fn(|k| {
                    axis_angle_to_matrix(
                        Vec3::new(0.2, 0.4 + 0.1 * k as f64, -0.3) * (1.5 * s).sin(),
                    )
                });
                let acc =
                    std::array::from_fn(|k| Vec3::new(0.5, -1.0, 2.0) * (2.0 * s + k as f64).cos());
                (ori, acc)
            })
            .unzip();
        let imu = Imu {
            fps: 60.0,
            ori,
            acc,
        };
        Sequence {
            name: "imu".into(),
            frames,
            x: network_input(&imu),
            y: (0..frames * Y_FRAME).map(|i| i as f32).collect(),
            imu: Some(imu),
        }
    }

    /// With the error model at zero the recomputed input is the stored one; with the default
    /// errors the input differs by a plausible amount and the target is untouched.
    #[test]
    fn perturbed_windows_come_from_the_sensor_data() {
        let seqs = vec![imu_seq(40)];
        let spec = |perturb| BatchSpec {
            batch: 16,
            window: 20,
            cda: false,
            perturb,
        };
        let clean = sample_batch(&seqs, spec(None), &mut ChaCha8Rng::seed_from_u64(4));
        let zero = sample_batch(
            &seqs,
            spec(Some(SensorNoise::none())),
            &mut ChaCha8Rng::seed_from_u64(4),
        );
        assert_eq!(
            clean, zero,
            "zero errors are no augmentation (and no extra draws)"
        );
        // Errors of 1e-9 of the default: the input recomputed from the sensor data is the
        // stored one up to f32 rounding.
        let tiny = sample_batch(
            &seqs,
            spec(Some(SensorNoise::default().scaled(1e-9))),
            &mut ChaCha8Rng::seed_from_u64(4),
        );
        for (k, &(si, start, _)) in tiny.windows.iter().enumerate() {
            let len = tiny.shape.lengths[k];
            let x = &tiny.x[k * 20 * X_FRAME..(k * 20 + len) * X_FRAME];
            let stored = &seqs[si].x[start * X_FRAME..(start + len) * X_FRAME];
            let d = x
                .iter()
                .zip(stored)
                .fold(0.0_f32, |m, (a, b)| m.max((a - b).abs()));
            assert!(d < 1e-5, "window {k}: recomputed input differs by {d}");
        }
        let noisy = sample_batch(
            &seqs,
            spec(Some(SensorNoise::default())),
            &mut ChaCha8Rng::seed_from_u64(4),
        );
        let mut diffs = 0usize;
        for (k, &(si, start, _)) in noisy.windows.iter().enumerate() {
            let len = noisy.shape.lengths[k];
            let y = &seqs[si].y[start * Y_FRAME..(start + len) * Y_FRAME];
            assert_eq!(&noisy.y[k * 20 * Y_FRAME..(k * 20 + len) * Y_FRAME], y);
            let x = &noisy.x[k * 20 * X_FRAME..(k * 20 + len) * X_FRAME];
            let clean_x = &seqs[si].x[start * X_FRAME..(start + len) * X_FRAME];
            let d = x
                .iter()
                .zip(clean_x)
                .fold(0.0_f32, |m, (a, b)| m.max((a - b).abs()));
            // The default errors move rotation entries by up to ~0.2 and accelerations by up
            // to a few m/s² (scale drawn in [0, 1.5]); a window drawn at scale ≈ 0 may stay close.
            assert!(d < 10.0, "window {k}: {d}");
            diffs += usize::from(d > 1e-3);
        }
        assert!(diffs >= 12, "only {diffs} of 16 windows perturbed");
    }
}
