//! The error type of the crate.

use std::path::PathBuf;

/// Result of this crate.
pub type Result<T, E = VizError> = std::result::Result<T, E>;

/// Errors of rendering; each names the field, track, frame or file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VizError {
    /// The clip has no track.
    #[error("clip has no tracks: nothing to draw")]
    NoTracks,
    /// More tracks than the palette holds.
    #[error("clip has {tracks} tracks; at most {max} can be drawn")]
    TooManyTracks {
        /// Tracks given.
        tracks: usize,
        /// The most a clip may have (`MAX_TRACKS`).
        max: usize,
    },
    /// A track has no frames.
    #[error("track {track} (`{label}`) has zero frames")]
    NoFrames {
        /// Track index.
        track: usize,
        /// Track label.
        label: String,
    },
    /// Tracks of different lengths.
    #[error("track {track} (`{label}`) has {frames} frames, track 0 (`{first}`) has {expected}")]
    LengthMismatch {
        /// Track index.
        track: usize,
        /// Track label.
        label: String,
        /// Its frames.
        frames: usize,
        /// Frames of track 0.
        expected: usize,
        /// Label of track 0.
        first: String,
    },
    /// A position is NaN or infinite.
    #[error(
        "track {track} (`{label}`), frame {frame}, joint {joint} ({joint_name}): position is not finite"
    )]
    NonFinite {
        /// Track index.
        track: usize,
        /// Track label.
        label: String,
        /// Frame index.
        frame: usize,
        /// Joint index.
        joint: usize,
        /// SMPL joint name.
        joint_name: &'static str,
    },
    /// A clip field or option is out of range.
    #[error("`{field}`: {msg}")]
    Invalid {
        /// The field (`fps`, `panel_px`, `frame_errors_deg`, …).
        field: String,
        /// What is wrong.
        msg: String,
    },
    /// The image could not be encoded.
    #[error("{}: encoding failed: {msg}", path.display())]
    Encode {
        /// The file.
        path: PathBuf,
        /// The encoder's message.
        msg: String,
    },
    /// The file could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file (or its temporary name).
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl From<aagc_body::atomic::AtomicWriteError> for VizError {
    fn from(e: aagc_body::atomic::AtomicWriteError) -> Self {
        VizError::Io {
            path: e.path,
            source: e.source,
        }
    }
}
