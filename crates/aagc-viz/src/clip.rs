//! What is drawn: tracks of joint positions ([`Clip`]), the views and the options
//! ([`RenderOptions`]), and the RGB image a frame renders to.

use crate::error::{Result, VizError};
use aagc_body::Mat3;
use aagc_body::fk::joint_positions_with_offsets;
use aagc_body::graph::NUM_NODES;
use aagc_body::metrics::pose_from_nodes;
use aagc_body::skeleton::{NUM_JOINTS, Skeleton};

/// One frame of SMPL joint positions: `[24][3]`, metres, SMPL body axes (+Y up), root-relative.
pub type Joints = [[f64; 3]; NUM_JOINTS];

/// Default colour of a ground-truth track (grey-green), sRGB.
pub const GROUND_TRUTH_COLOR: [u8; 3] = [98, 140, 104];
/// Default colour of a prediction track (orange), sRGB.
pub const PREDICTION_COLOR: [u8; 3] = [236, 124, 28];
/// Most tracks in one clip (the fixed palette has room for this many).
pub const MAX_TRACKS: usize = 8;
/// Smallest bounding-box extent used for the shared scale, metres (a still point does not
/// blow up to the whole panel).
pub const MIN_EXTENT_M: f64 = 0.25;
/// Smallest and largest accepted `panel_px`.
pub const PANEL_PX_RANGE: std::ops::RangeInclusive<u32> = 64..=2048;

/// One skeleton sequence to draw in its own column.
#[derive(Clone, Debug, PartialEq)]
pub struct Track {
    /// Column label, e.g. `ground truth` or `prediction`.
    pub label: String,
    /// Base colour, sRGB.
    pub color: [u8; 3],
    /// Joint positions per frame, `[T][24][3]`, metres, SMPL body axes (+Y up), root-relative.
    pub frames: Vec<Joints>,
}

/// What to render: tracks of equal length and optional per-frame errors.
#[derive(Clone, Debug, PartialEq)]
pub struct Clip {
    /// Title in the header (sequence name, model).
    pub title: String,
    /// Frame rate of the tracks, Hz (60 for everything the pipeline writes).
    pub fps: f64,
    /// The tracks, one column each, left to right.
    pub tracks: Vec<Track>,
    /// Ang Err per frame, degrees, `[T]` (`aagc_body::metrics::PaperFrameErrors::ang_err_deg`).
    pub frame_errors_deg: Option<Vec<f64>>,
    /// Pos Err per frame, centimetres, `[T]` (`PaperFrameErrors::pos_err_cm`).
    pub frame_errors_cm: Option<Vec<f64>>,
}

impl Clip {
    /// Ground truth beside prediction from the 15 pelvis-relative node rotations per frame
    /// (`[T][15]`, projected to SO(3); the network's output layout), with the metrics' FK
    /// ([`positions_from_nodes`]) and per-frame Ang Err / Pos Err from
    /// `aagc_body::metrics::paper_errors` on `skeleton`. Tracks `ground truth`
    /// ([`GROUND_TRUTH_COLOR`]) and `prediction` ([`PREDICTION_COLOR`]); without `truth` the
    /// prediction alone and no errors.
    ///
    /// # Errors
    /// `truth` and `pred` of different lengths, or no frames.
    pub fn from_nodes(
        title: impl Into<String>,
        fps: f64,
        truth: Option<&[[Mat3; NUM_NODES]]>,
        pred: &[[Mat3; NUM_NODES]],
        skeleton: &Skeleton,
    ) -> Result<Clip> {
        let mut clip = Clip {
            title: title.into(),
            fps,
            tracks: Vec::new(),
            frame_errors_deg: None,
            frame_errors_cm: None,
        };
        if let Some(truth) = truth {
            if truth.len() != pred.len() {
                return Err(VizError::LengthMismatch {
                    track: 1,
                    label: "prediction".into(),
                    frames: pred.len(),
                    expected: truth.len(),
                    first: "ground truth".into(),
                });
            }
            let e = aagc_body::metrics::paper_errors(pred, truth, skeleton, fps);
            clip.frame_errors_deg = Some(e.ang_err_deg);
            clip.frame_errors_cm = Some(e.pos_err_cm);
            clip.tracks.push(Track {
                label: "ground truth".into(),
                color: GROUND_TRUTH_COLOR,
                frames: positions_from_nodes(truth, skeleton),
            });
        }
        clip.tracks.push(Track {
            label: "prediction".into(),
            color: PREDICTION_COLOR,
            frames: positions_from_nodes(pred, skeleton),
        });
        clip.validate()?;
        Ok(clip)
    }

    /// The clip cut to its first `frames` frames (tracks and errors; no-op when shorter).
    pub fn truncated(mut self, frames: usize) -> Clip {
        for t in &mut self.tracks {
            t.frames.truncate(frames);
        }
        for e in [&mut self.frame_errors_deg, &mut self.frame_errors_cm]
            .into_iter()
            .flatten()
        {
            e.truncate(frames);
        }
        self
    }

    /// Frames per track (of the first track; [`Clip::validate`] checks they agree).
    pub fn frames(&self) -> usize {
        self.tracks.first().map_or(0, |t| t.frames.len())
    }

    /// Checks the clip: at least one and at most [`MAX_TRACKS`] tracks, all with the same
    /// number (≥ 1) of frames, every position finite, `fps` finite and positive, error vectors
    /// of the same length with finite values.
    pub fn validate(&self) -> Result<()> {
        if self.tracks.is_empty() {
            return Err(VizError::NoTracks);
        }
        if self.tracks.len() > MAX_TRACKS {
            return Err(VizError::TooManyTracks {
                tracks: self.tracks.len(),
                max: MAX_TRACKS,
            });
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(VizError::Invalid {
                field: "fps".into(),
                msg: format!("{} is not a positive frame rate", self.fps),
            });
        }
        let want = self.tracks[0].frames.len();
        for (i, t) in self.tracks.iter().enumerate() {
            if t.frames.is_empty() {
                return Err(VizError::NoFrames {
                    track: i,
                    label: t.label.clone(),
                });
            }
            if t.frames.len() != want {
                return Err(VizError::LengthMismatch {
                    track: i,
                    label: t.label.clone(),
                    frames: t.frames.len(),
                    expected: want,
                    first: self.tracks[0].label.clone(),
                });
            }
            for (f, joints) in t.frames.iter().enumerate() {
                if let Some(j) = joints.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
                    return Err(VizError::NonFinite {
                        track: i,
                        label: t.label.clone(),
                        frame: f,
                        joint: j,
                        joint_name: aagc_body::skeleton::JOINT_NAMES[j],
                    });
                }
            }
        }
        for (field, errs) in [
            ("frame_errors_deg", &self.frame_errors_deg),
            ("frame_errors_cm", &self.frame_errors_cm),
        ] {
            let Some(e) = errs else { continue };
            if e.len() != want {
                return Err(VizError::Invalid {
                    field: field.into(),
                    msg: format!("{} values for {want} frames", e.len()),
                });
            }
            if let Some(f) = e.iter().position(|v| !v.is_finite()) {
                return Err(VizError::Invalid {
                    field: field.into(),
                    msg: format!("frame {f}: {} is not finite", e[f]),
                });
            }
        }
        Ok(())
    }
}

/// A panel's viewing direction (see the crate doc for the axes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum View {
    /// From in front: image right = +X (the subject's left), image up = +Y.
    Front,
    /// From the subject's right: image right = +Z (the subject's front), image up = +Y.
    Side,
}

impl View {
    /// Label in the panel, `front` or `side`.
    pub fn name(self) -> &'static str {
        match self {
            View::Front => "front",
            View::Side => "side",
        }
    }

    /// Index of the world axis drawn horizontally (0 = x, 2 = z).
    pub(crate) fn horizontal_axis(self) -> usize {
        match self {
            View::Front => 0,
            View::Side => 2,
        }
    }
}

/// How to render.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Side of one square panel, pixels (in [`PANEL_PX_RANGE`]; 240 is a good size).
    pub panel_px: u32,
    /// Most frames a GIF gets (after `stride`).
    pub max_frames: usize,
    /// Source frames per GIF frame (1 = every frame; 2 halves a 60 Hz clip to 30 fps).
    pub stride: usize,
    /// Panel rows, top to bottom (default front, side).
    pub views: Vec<View>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            panel_px: 240,
            max_frames: 300,
            stride: 2,
            views: vec![View::Front, View::Side],
        }
    }
}

impl RenderOptions {
    /// Checks the options (`panel_px` in range, `stride` and `max_frames` ≥ 1, a view).
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, msg: String| {
            Err(VizError::Invalid {
                field: field.into(),
                msg,
            })
        };
        if !PANEL_PX_RANGE.contains(&self.panel_px) {
            return bad(
                "panel_px",
                format!(
                    "{} is outside {}..={}",
                    self.panel_px,
                    PANEL_PX_RANGE.start(),
                    PANEL_PX_RANGE.end()
                ),
            );
        }
        if self.stride == 0 {
            return bad("stride", "must be at least 1".into());
        }
        if self.max_frames == 0 {
            return bad("max_frames", "must be at least 1".into());
        }
        if self.views.is_empty() {
            return bad("views", "no view to draw".into());
        }
        Ok(())
    }
}

/// An RGB image, row-major, 3 bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `[height][width][3]` sRGB bytes.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// The colour at `(x, y)` (`None` outside).
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        (x < self.width && y < self.height).then(|| {
            let i = 3 * (y as usize * self.width as usize + x as usize);
            [self.data[i], self.data[i + 1], self.data[i + 2]]
        })
    }
}

/// Root-relative joint positions from the 15 pelvis-relative node rotations of each frame
/// (`[T][15]`, projected to SO(3)), exactly as `aagc_body::metrics` computes Pos Err: root
/// identity at the origin, non-node joints identity local rotation
/// ([`pose_from_nodes`]), FK with `skeleton`'s bone offsets. `[T][24][3]`, metres, SMPL axes.
pub fn positions_from_nodes(nodes: &[[Mat3; NUM_NODES]], skeleton: &Skeleton) -> Vec<Joints> {
    let off = skeleton.offsets();
    nodes
        .iter()
        .map(|n| {
            let p =
                joint_positions_with_offsets(&pose_from_nodes(n), aagc_body::Vec3::zeros(), &off);
            std::array::from_fn(|j| [p[j].x, p[j].y, p[j].z])
        })
        .collect()
}
