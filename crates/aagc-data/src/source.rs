//! What readers hand on before any processing: a motion in a source file's own skeleton, units
//! and axes, before retargeting; and measured IMU data as read ([`RawImu`]), before gap filling
//! and normalisation. Also how readers open text files ([`read_text`]: gzip-compressed ones are
//! decompressed transparently) and how a file's kind and sequence stem are told from its name
//! ([`motion_extension`], [`motion_stem`]: a trailing `.gz` is looked through).

use aagc_body::rotation::project_so3;
use aagc_body::sensors::{NUM_SENSORS, SENSOR_NAMES};
use aagc_body::{Mat3, Vec3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The vertical axis of a source file's world.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// +Y up (SMPL, most BVH): axes are kept.
    Y,
    /// +Z up (Blender-style BVH, AMASS): `(x, y, z) → (x, z, −y)` into SMPL axes.
    Z,
}

impl UpAxis {
    /// The proper rotation `C` taking source coordinates to SMPL axes (`v_smpl = C v_src`);
    /// rotations transform as `C R Cᵀ`.
    pub fn to_smpl(self) -> Mat3 {
        match self {
            UpAxis::Y => Mat3::identity(),
            UpAxis::Z => Mat3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0),
        }
    }
}

/// A source skeleton: joints with parents and parent-relative rest offsets in source units and
/// axes. The rest pose is the pose with every local rotation the identity.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceSkeleton {
    /// Joint names as the file spells them.
    pub names: Vec<String>,
    /// Parent of each joint (`None` for the root); parents precede children.
    pub parents: Vec<Option<usize>>,
    /// Rest offset of each joint from its parent (the root's offset is its rest position).
    pub offsets: Vec<Vec3>,
    /// Offset of a joint's end site (BVH `End Site`, ASF leaf bone end), if it has one.
    pub end_sites: Vec<Option<Vec3>>,
}

impl SourceSkeleton {
    /// Number of joints.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// `true` when there are no joints.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The index of a joint by exact name.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Rest-pose joint positions (source units and axes), root at its rest offset.
    pub fn rest_positions(&self) -> Vec<Vec3> {
        let mut p: Vec<Vec3> = Vec::with_capacity(self.len());
        for j in 0..self.len() {
            let base = self.parents[j].map(|q| p[q]).unwrap_or_else(Vec3::zeros);
            p.push(base + self.offsets[j]);
        }
        p
    }
}

/// An articulated motion as read from a file, before retargeting.
///
/// # Shapes
/// `root_pos: [T]` (source units and axes), `local: [T][J]` local rotations relative to the
/// rest pose, in the source axes (`G[j] = G[parent] · local[j]`, `p[j] = p[parent] + G[parent] ·
/// offset[j]`).
#[derive(Clone, Debug, PartialEq)]
pub struct SourceMotion {
    /// The file it came from (for messages).
    pub path: PathBuf,
    /// Source format label, e.g. `"bvh"`, `"asf/amc"`.
    pub format: &'static str,
    /// The skeleton.
    pub skeleton: SourceSkeleton,
    /// Frames per second as stated by the file.
    pub fps: f64,
    /// World position of the root joint per frame.
    pub root_pos: Vec<Vec3>,
    /// Local joint rotations per frame.
    pub local: Vec<Vec<Mat3>>,
    /// Up axis if the format fixes it (ASF/AMC: Y); `None` lets the retargeter detect it.
    pub up: Option<UpAxis>,
}

impl SourceMotion {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.local.len()
    }

    /// Global joint rotations of frame `t` (source axes).
    pub fn global(&self, t: usize) -> Vec<Mat3> {
        let mut g: Vec<Mat3> = Vec::with_capacity(self.skeleton.len());
        for j in 0..self.skeleton.len() {
            let r = match self.skeleton.parents[j] {
                Some(q) => g[q] * self.local[t][j],
                None => self.local[t][j],
            };
            g.push(r);
        }
        g
    }

    /// World joint positions of frame `t` (source units and axes).
    pub fn positions(&self, t: usize) -> Vec<Vec3> {
        let g = self.global(t);
        let mut p: Vec<Vec3> = Vec::with_capacity(self.skeleton.len());
        for j in 0..self.skeleton.len() {
            let v = match self.skeleton.parents[j] {
                Some(q) => p[q] + g[q] * self.skeleton.offsets[j],
                None => self.root_pos[t],
            };
            p.push(v);
        }
        p
    }
}

/// Largest entry of `RᵀR − I` accepted for a measured orientation before projection.
pub const ORTHONORMAL_TOL: f64 = 0.05;

/// Measured IMU data in sensor order, possibly with missing (non-finite) values.
///
/// # Shapes
/// `ori: [T][6]` (sensor → world), `acc: [T][6]` (world, m/s²).
#[derive(Clone, Debug, PartialEq)]
pub struct RawImu {
    /// Orientations.
    pub ori: Vec<[Mat3; NUM_SENSORS]>,
    /// Free accelerations.
    pub acc: Vec<[Vec3; NUM_SENSORS]>,
}

impl RawImu {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.ori.len()
    }

    /// Drops `start` frames at the beginning and `end` at the end.
    pub fn trim(&mut self, start: usize, end: usize) {
        let t = self.frames();
        let keep = start.min(t)..t.saturating_sub(end).max(start.min(t));
        self.ori = self.ori[keep.clone()].to_vec();
        self.acc = self.acc[keep].to_vec();
    }
}

/// Projects every orientation onto SO(3); `Err` names the first frame and sensor further than
/// [`ORTHONORMAL_TOL`] from orthonormal.
pub fn project_orientations(raw: &mut RawImu) -> std::result::Result<(), String> {
    for (t, frame) in raw.ori.iter_mut().enumerate() {
        for (k, r) in frame.iter_mut().enumerate() {
            let dev = (r.transpose() * *r - Mat3::identity()).amax();
            if dev.is_nan() || dev > ORTHONORMAL_TOL || r.determinant() <= 0.0 {
                return Err(format!(
                    "frame {t}, sensor {k} ({}): orientation is not a rotation (max |RᵀR − I| = {dev:.3}, det {:.3})",
                    SENSOR_NAMES[k],
                    r.determinant()
                ));
            }
            *r = project_so3(r);
        }
    }
    Ok(())
}

/// `true` when the file name ends in `.gz` (any case): the file is gzip-compressed.
pub fn is_gzip(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
}

/// Reads a UTF-8 text file whole; a name ending in `.gz` ([`is_gzip`]) is gunzipped on the fly
/// (every gzip member, as `gzip -d` does). Errors are [`crate::DataError::Io`] naming the file
/// (missing file, corrupt or truncated gzip data, invalid UTF-8).
pub fn read_text(path: &Path) -> crate::Result<String> {
    use crate::limits::{MAX_INPUT_FILE_BYTES, open_regular, read_capped};
    let file = open_regular(path)?;
    let bytes = if is_gzip(path) {
        read_capped(
            path,
            flate2::read::MultiGzDecoder::new(std::io::BufReader::new(file)),
            "the decompressed text",
            MAX_INPUT_FILE_BYTES,
        )?
    } else {
        read_capped(path, file, "the file", MAX_INPUT_FILE_BYTES)?
    };
    String::from_utf8(bytes).map_err(|e| {
        crate::DataError::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
            ),
        )
    })
}

/// The file name without a trailing `.gz` (any case), e.g. `walk.bvh.gz` → `walk.bvh`.
fn name_without_gz(path: &Path) -> Option<&str> {
    let name = path.file_name()?.to_str()?;
    Some(match name.len().checked_sub(3) {
        Some(k) if name.is_char_boundary(k) && name[k..].eq_ignore_ascii_case(".gz") => &name[..k],
        _ => name,
    })
}

/// The extension that decides a file's kind, lower case, looking through a trailing `.gz`:
/// `walk.BVH` → `bvh`, `02_01.amc.gz` → `amc`, `x.gz` → `""`, `README` → `""`.
pub fn motion_extension(path: &Path) -> String {
    match name_without_gz(path).and_then(|n| n.rsplit_once('.')) {
        Some((stem, ext)) if !stem.is_empty() => ext.to_ascii_lowercase(),
        _ => String::new(),
    }
}

/// The file name without `.gz` and without the kind extension ([`motion_extension`]):
/// `02_01.amc.gz` → `02_01`, `02.asf` → `02`, `walk.bvh.gz` → `walk`.
pub fn motion_stem(path: &Path) -> Option<String> {
    let name = name_without_gz(path)?;
    Some(match name.rsplit_once('.') {
        Some((stem, _)) if !stem.is_empty() => stem.to_string(),
        _ => name.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// gzip-compresses `text` into `path` as `members` concatenated gzip members.
    fn write_gz(path: &Path, text: &str, members: usize) {
        let mut out = Vec::new();
        let chunk = text.len().div_ceil(members.max(1));
        for part in text.as_bytes().chunks(chunk.max(1)) {
            let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
            enc.write_all(part).unwrap();
            out.extend(enc.finish().unwrap());
        }
        std::fs::write(path, out).unwrap();
    }

    #[test]
    fn file_kinds_and_stems_look_through_gz() {
        // (file name, kind extension, stem).
        let cases = [
            ("walk.bvh", "bvh", "walk"),
            ("walk.BVH", "bvh", "walk"),
            ("walk.bvh.gz", "bvh", "walk"),
            ("walk.bvh.GZ", "bvh", "walk"),
            ("02_01.amc.gz", "amc", "02_01"),
            ("02.asf.gz", "asf", "02"),
            ("a.b.npz.gz", "npz", "a.b"),
            ("x.gz", "", "x"),
            ("README", "", "README"),
            (".bvh", "", ".bvh"),
        ];
        for (name, ext, stem) in cases {
            let p = Path::new("/data/sub").join(name);
            assert_eq!(motion_extension(&p), ext, "{name}");
            assert_eq!(motion_stem(&p).as_deref(), Some(stem), "{name}");
            assert_eq!(
                is_gzip(&p),
                name.to_ascii_lowercase().ends_with(".gz"),
                "{name}"
            );
        }
    }

    #[test]
    fn read_text_gunzips_every_member_and_names_the_file_on_errors() {
        let dir = tempfile::tempdir().unwrap();
        let text = "HIERARCHY\nROOT a\n{\n  OFFSET 0 0 0\n}\nMOTION\n".repeat(50);
        let plain = dir.path().join("m.bvh");
        std::fs::write(&plain, &text).unwrap();
        assert_eq!(read_text(&plain).unwrap(), text);
        for members in [1, 3] {
            let gz = dir.path().join(format!("m{members}.bvh.gz"));
            write_gz(&gz, &text, members);
            assert_eq!(read_text(&gz).unwrap(), text, "{members} member(s)");
        }
        // Not gzip data, a truncated stream, a missing file: I/O errors naming the file.
        let bad = dir.path().join("bad.bvh.gz");
        std::fs::write(&bad, &text).unwrap();
        let cut = dir.path().join("cut.bvh.gz");
        write_gz(&cut, &text, 1);
        let bytes = std::fs::read(&cut).unwrap();
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        for p in [bad, cut, dir.path().join("none.bvh.gz")] {
            match read_text(&p) {
                Err(e @ crate::DataError::Io { .. }) => {
                    assert!(e.to_string().contains(&p.display().to_string()), "{e}")
                }
                other => panic!("{}: expected an I/O error, got {other:?}", p.display()),
            }
        }
    }
}
