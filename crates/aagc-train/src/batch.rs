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

use aagc_body::mirror::{mirror_input, mirror_target};
use aagc_body::normalize::{INPUT_FEATURES, OUTPUT_FEATURES};
use aagc_data::shard::Dataset;
use aagc_model::reference::SeqShape;
use rand::Rng;
use std::path::Path;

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
            out.push(Sequence {
                name: format!("{label}/{}", meta.name),
                frames: d.frames,
                x: d.x,
                y: d.y,
            });
        }
    }
    Ok(out)
}

/// Batch settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BatchSpec {
    /// Windows per batch.
    pub batch: usize,
    /// Frames per window.
    pub window: usize,
    /// Mirror each window with probability ½.
    pub cda: bool,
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
        let xs = &s.x[start * X_FRAME..(start + len) * X_FRAME];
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
        }
    }

    #[test]
    fn windows_are_copied_from_their_source_and_short_ones_padded() {
        let seqs = vec![seq("long", 50, 0.0), seq("short", 5, 1e6)];
        let spec = BatchSpec {
            batch: 64,
            window: 10,
            cda: true,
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
        };
        let b = sample_batch(&seqs, spec, &mut ChaCha8Rng::seed_from_u64(9));
        let share_a = b.windows.iter().filter(|w| w.0 == 0).count() as f64 / 4000.0;
        // Binomial standard deviation at n = 4000, p = 0.75 is 0.007: ±0.03 is over 4 sigma.
        assert!((share_a - 0.75).abs() < 0.03, "{share_a}");
        assert!(b.windows.iter().all(|w| !w.2), "no mirroring without CDA");
    }
}
