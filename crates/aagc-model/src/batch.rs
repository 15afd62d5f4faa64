//! The shape of a batch of padded sequences ([`SeqShape`]) and the dropout masks of a
//! network's cells ([`Dropout`]): what every forward and backward pass takes besides the
//! parameters and the data. The semantics of the masks are in [`crate::reference`] ("Dropout").

#[cfg(any(test, feature = "train"))]
use rand::Rng;

use crate::error::{ModelError, Result};
use crate::float::Float;
use crate::params::Dims;

/// Batch size, padded sequence length and the valid length of each sequence.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SeqShape {
    /// Batch size B.
    pub batch: usize,
    /// Padded frames T.
    pub frames: usize,
    /// Valid frames per sequence, each `≤ frames`.
    pub lengths: Vec<usize>,
}

impl SeqShape {
    /// `batch` sequences of `frames` valid frames each.
    pub fn full(batch: usize, frames: usize) -> Self {
        SeqShape {
            batch,
            frames,
            lengths: vec![frames; batch],
        }
    }

    /// `lengths.len()` sequences padded to `frames`; an error if a length exceeds `frames`.
    pub fn padded(frames: usize, lengths: Vec<usize>) -> Result<Self> {
        let s = SeqShape {
            batch: lengths.len(),
            frames,
            lengths,
        };
        s.check()?;
        Ok(s)
    }

    /// Checks `lengths.len() == batch` and every length `≤ frames`.
    pub fn check(&self) -> Result<()> {
        if self.lengths.len() != self.batch {
            return Err(ModelError::input(
                "lengths",
                format!("{} lengths for batch {}", self.lengths.len(), self.batch),
            ));
        }
        if let Some((b, l)) = self
            .lengths
            .iter()
            .enumerate()
            .find(|(_, l)| **l > self.frames)
        {
            return Err(ModelError::input(
                "lengths",
                format!("sequence {b} has length {l} > {} frames", self.frames),
            ));
        }
        Ok(())
    }

    /// Total valid frames `Σ_b lengths[b]`.
    pub fn valid_frames(&self) -> usize {
        self.lengths.iter().sum()
    }

    /// Whether frame `t` of sequence `b` is valid.
    pub fn is_valid(&self, b: usize, t: usize) -> bool {
        t < self.lengths[b]
    }

    /// The frames of sequence `b` in the order a direction visits them.
    pub fn order(&self, b: usize, backward: bool) -> Vec<usize> {
        let len = self.lengths[b];
        if backward {
            (0..len).rev().collect()
        } else {
            (0..len).collect()
        }
    }
}

/// A dropout multiplier mask for one cell input, `[B, N, F]` (shared over time) or
/// `[B, T, N, F]` (per frame), row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Mask<T> {
    /// The multipliers.
    pub data: Vec<T>,
    /// `true`: one mask per frame `[B, T, N, F]`; `false`: one per sequence `[B, N, F]`.
    pub per_step: bool,
}

impl<T: Float> Mask<T> {
    /// The same mask in another float type.
    pub fn cast<U: Float>(&self) -> Mask<U> {
        Mask {
            data: self.data.iter().map(|v| U::from_f64(v.to_f64())).collect(),
            per_step: self.per_step,
        }
    }

    /// The `[N·F]` slice that multiplies frame `t` of sequence `b`.
    pub fn slice(&self, b: usize, t: usize, frames: usize, size: usize) -> &[T] {
        let o = if self.per_step {
            (b * frames + t) * size
        } else {
            b * size
        };
        &self.data[o..o + size]
    }

    /// Inverted-dropout mask: each entry 0 with probability `p`, else `1/(1−p)`. Training
    /// code (feature `train`).
    #[cfg(any(test, feature = "train"))]
    pub fn sample(
        rng: &mut impl Rng,
        p: f64,
        shape: &SeqShape,
        size: usize,
        per_step: bool,
    ) -> Self {
        let count = shape.batch * size * if per_step { shape.frames } else { 1 };
        let keep = T::from_f64(1.0 / (1.0 - p));
        let data = (0..count)
            .map(|_| {
                if rng.random::<f64>() < p {
                    T::ZERO
                } else {
                    keep
                }
            })
            .collect();
        Mask { data, per_step }
    }

    fn check(&self, what: &str, shape: &SeqShape, size: usize) -> Result<()> {
        let want = shape.batch * size * if self.per_step { shape.frames } else { 1 };
        if self.data.len() != want {
            return Err(ModelError::input(
                what,
                format!(
                    "{} values, expected {want} ({} mask of {size} per {})",
                    self.data.len(),
                    if self.per_step { "per-frame" } else { "shared" },
                    if self.per_step { "frame" } else { "sequence" }
                ),
            ));
        }
        Ok(())
    }
}

/// The two masks of one cell: on its input `x_t` (`[·, N, In]`) and on `h_{t−1}` (`[·, N, H]`).
#[derive(Clone, Debug, PartialEq)]
pub struct CellMasks<T> {
    /// Multiplies the cell input `x_t`.
    pub x: Mask<T>,
    /// Multiplies the recurrent input `h_{t−1}`.
    pub h: Mask<T>,
}

/// Dropout masks for every cell: `cells[layer][direction]`, direction 0 = forward, 1 = backward.
#[derive(Clone, Debug, PartialEq)]
pub struct Dropout<T> {
    /// Per layer, per direction.
    pub cells: Vec<Vec<CellMasks<T>>>,
    /// The masks of the position stages of a TransPose-style pipeline ([`crate::tp`]; these
    /// `cells` are stage 3's), empty otherwise.
    pub stages: Vec<Dropout<T>>,
}

impl<T: Float> Dropout<T> {
    /// The same masks in another float type.
    pub fn cast<U: Float>(&self) -> Dropout<U> {
        Dropout {
            cells: self
                .cells
                .iter()
                .map(|l| {
                    l.iter()
                        .map(|c| CellMasks {
                            x: c.x.cast(),
                            h: c.h.cast(),
                        })
                        .collect()
                })
                .collect(),
            stages: self.stages.iter().map(|d| d.cast()).collect(),
        }
    }

    /// Draws inverted-dropout masks for every cell of a network of `dims`: probability `p_x`
    /// on cell inputs, `p_h` on recurrent inputs. Training code (feature `train`).
    #[cfg(any(test, feature = "train"))]
    pub fn sample(
        rng: &mut impl Rng,
        dims: &Dims,
        shape: &SeqShape,
        p_x: f64,
        p_h: f64,
        per_step: bool,
    ) -> Self {
        let dirs = if dims.bidirectional { 2 } else { 1 };
        let n = dims.nodes;
        let cells = (0..dims.layers)
            .map(|_| {
                (0..dirs)
                    .map(|_| CellMasks {
                        x: Mask::sample(rng, p_x, shape, n * dims.hidden, per_step),
                        h: Mask::sample(rng, p_h, shape, n * dims.hidden, per_step),
                    })
                    .collect()
            })
            .collect();
        Dropout {
            cells,
            stages: Vec::new(),
        }
    }

    /// Checks the mask sizes against the network and the batch.
    pub fn check(&self, dims: &Dims, shape: &SeqShape) -> Result<()> {
        let dirs = if dims.bidirectional { 2 } else { 1 };
        if self.cells.len() != dims.layers || self.cells.iter().any(|c| c.len() != dirs) {
            return Err(ModelError::input(
                "dropout",
                format!(
                    "masks for {:?} cells per layer, the network has {} layers × {dirs}",
                    self.cells.iter().map(|c| c.len()).collect::<Vec<_>>(),
                    dims.layers
                ),
            ));
        }
        for (l, layer) in self.cells.iter().enumerate() {
            for (d, m) in layer.iter().enumerate() {
                let p = crate::config::cell_prefix(l, d == 1);
                m.x.check(&format!("dropout.{p}.x"), shape, dims.nodes * dims.hidden)?;
                m.h.check(&format!("dropout.{p}.h"), shape, dims.nodes * dims.hidden)?;
            }
        }
        Ok(())
    }
}
