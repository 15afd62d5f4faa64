//! BVH reader: hierarchy, any channel order per joint, CRLF or LF, any indentation.
//!
//! # What is read
//! - `HIERARCHY` with one `ROOT`, nested `JOINT`s and `End Site`s. Each joint needs an `OFFSET`
//!   (three numbers on the same line); `CHANNELS n c1 … cn` lists its channels on one line, in any
//!   order, from `Xposition Yposition Zposition Xrotation Yrotation Zrotation` (case-sensitive, as
//!   the format defines them). A joint without `CHANNELS` has none. A joint name is the rest of its
//!   line (so names may contain spaces); `{` may close that line or stand on the next one.
//! - `MOTION`, `Frames: N`, `Frame Time: dt`, then one line per frame with one value per channel
//!   in hierarchy order. Blank lines are skipped; leading/trailing whitespace, tabs and `\r` (CRLF
//!   files, or a mix) are ignored, and a UTF-8 BOM is dropped.
//!
//! # Decisions
//! - **Rotation** of a joint = [`euler_to_matrix`] of its rotation channels in the listed order
//!   (BVH: the first listed is outermost, `R = R_a0 · R_a1 · R_a2`), degrees → radians.
//! - **Position channels replace the matching component of the joint's `OFFSET`** in that frame;
//!   components without a channel keep the `OFFSET` value. For the root this makes the channels its
//!   world position. This was checked on the data, not assumed: in
//!   `smpl_motion/momask_template_aistpp_gBR_smpl_skeleton.bvh` the root `OFFSET` is the SMPL
//!   pelvis rest joint `(-0.0018, -0.2233, 0.0282)` and the position channels of frame 0 are
//!   exactly `trans_m + pelvis_rest` of the AIST++ npz (the SMPL pelvis position), so adding the
//!   `OFFSET` would misplace the body by 0.22 m (test `momask_bvh_matches_fk_of_the_aistpp_npz`).
//!   Non-root joints are treated the same way (replace, not add), which is the convention of
//!   Daniel Holden's widely copied `BVH.py` loader (positions start as the offsets; position
//!   channels overwrite them).
//! - [`SourceMotion`] has fixed bone offsets, so **position channels on a non-root joint must be
//!   constant over the frames** (exporters that write six channels per joint write the rest
//!   translation in every frame); the constant is folded into the skeleton offset. One exception:
//!   **the root's only child may carry the body translation** (the Bandai-Namco files put the
//!   root translation on `Hips` under a still container root `joint_Root`). Its varying
//!   translation is folded into the root: per frame the root position becomes the child's world
//!   position `p_root + R_root · t_child` and the child's offset zero, so every joint below keeps
//!   its exact world position (only the container root, which nothing else hangs from, moves onto
//!   the child). Any other varying bone translation is rejected with [`DataError::Frame`] naming
//!   the joint and the frame, rather than silently dropped.
//! - `.bvh.gz` is read the same way after gunzipping ([`read_bvh`] through
//!   [`crate::source::read_text`]).
//! - `fps = 1 / Frame Time` (a `Frame Time` of `0.016667` gives 59.9988 fps;
//!   [`crate::pipeline::resample::to_target_fps`] snaps that to 60).
//! - The file does not fix the up axis: `up = None` (the joint map or the retargeter decides).
//! - Rejected as [`DataError::Parse`] with the 1-based line: unknown keywords or channel names,
//!   missing or malformed numbers, a second `ROOT`, duplicate joint names, a joint with two `End
//!   Site`s, unbalanced braces, a truncated file, a frame line with the wrong number of values
//!   (the message names the 0-based frame and the expected and found counts), non-finite values,
//!   fewer or more frame lines than `Frames:` states, and a non-positive `Frame Time`.

use crate::{DataError, Result, SourceMotion, SourceSkeleton};
use aagc_body::Vec3;
use aagc_body::rotation::{Axis, euler_to_matrix};
use std::path::Path;

/// One BVH channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Channel {
    /// Translation along an axis, source units.
    Position(Axis),
    /// Rotation about an axis, degrees.
    Rotation(Axis),
}

impl Channel {
    fn parse(s: &str) -> Option<Channel> {
        Some(match s {
            "Xposition" => Channel::Position(Axis::X),
            "Yposition" => Channel::Position(Axis::Y),
            "Zposition" => Channel::Position(Axis::Z),
            "Xrotation" => Channel::Rotation(Axis::X),
            "Yrotation" => Channel::Rotation(Axis::Y),
            "Zrotation" => Channel::Rotation(Axis::Z),
            _ => return None,
        })
    }
}

fn axis_index(a: Axis) -> usize {
    match a {
        Axis::X => 0,
        Axis::Y => 1,
        Axis::Z => 2,
    }
}

/// A joint while the hierarchy is read.
struct RawJoint {
    name: String,
    parent: Option<usize>,
    offset: Option<Vec3>,
    channels: Vec<Channel>,
    end_site: Option<Vec3>,
    /// Line of the `ROOT`/`JOINT` keyword (for messages).
    line: usize,
}

/// A cursor over the whitespace-separated tokens of the hierarchy lines.
struct Tokens<'a> {
    path: &'a Path,
    /// `(1-based line number, tokens)` of every line before `MOTION`.
    lines: Vec<(usize, Vec<&'a str>)>,
    li: usize,
    ti: usize,
    /// Line number to report at end of input.
    eof_line: usize,
}

impl<'a> Tokens<'a> {
    fn err(&self, line: usize, msg: impl Into<String>) -> DataError {
        DataError::Parse {
            path: self.path.to_path_buf(),
            line,
            msg: msg.into(),
        }
    }

    fn skip_exhausted(&mut self) {
        while self.li < self.lines.len() && self.ti >= self.lines[self.li].1.len() {
            self.li += 1;
            self.ti = 0;
        }
    }

    /// The next token and its line.
    fn next(&mut self) -> Option<(usize, &'a str)> {
        self.skip_exhausted();
        let (line, toks) = self.lines.get(self.li)?;
        let t = toks[self.ti];
        self.ti += 1;
        Some((*line, t))
    }

    /// The next token, which must exist (`what` names what was expected).
    fn expect_any(&mut self, what: &str) -> Result<(usize, &'a str)> {
        self.next().ok_or_else(|| {
            self.err(
                self.eof_line,
                format!("unexpected end of file: expected {what}"),
            )
        })
    }

    /// The next token, which must equal `want`.
    fn expect(&mut self, want: &str) -> Result<usize> {
        let (line, t) = self.expect_any(&format!("`{want}`"))?;
        if t != want {
            return Err(self.err(line, format!("expected `{want}`, found `{t}`")));
        }
        Ok(line)
    }

    /// The remaining tokens of the line of the token just read (consumed).
    fn rest_of_line(&mut self) -> &[&'a str] {
        match self.lines.get(self.li) {
            Some((_, toks)) if self.ti <= toks.len() => {
                let r = &toks[self.ti..];
                self.ti = toks.len();
                r
            }
            _ => &[],
        }
    }
}

fn parse_f64(path: &Path, line: usize, s: &str, what: &str) -> Result<f64> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(DataError::Parse {
            path: path.to_path_buf(),
            line,
            msg: format!("{what}: `{s}` is not a finite number"),
        }),
    }
}

/// Reads `OFFSET x y z` (the keyword already consumed on `line`).
fn read_offset(tok: &mut Tokens<'_>, line: usize) -> Result<Vec3> {
    let vals: Vec<&str> = tok.rest_of_line().to_vec();
    if vals.len() != 3 {
        return Err(tok.err(
            line,
            format!("OFFSET needs 3 numbers on its line, found {}", vals.len()),
        ));
    }
    let mut v = Vec3::zeros();
    for (i, s) in vals.iter().enumerate() {
        v[i] = parse_f64(tok.path, line, s, "OFFSET")?;
    }
    Ok(v)
}

/// Parses the hierarchy; returns the joints.
fn parse_hierarchy(tok: &mut Tokens<'_>) -> Result<Vec<RawJoint>> {
    let (line, first) = tok.expect_any("`HIERARCHY`")?;
    if first != "HIERARCHY" {
        return Err(tok.err(line, format!("expected `HIERARCHY`, found `{first}`")));
    }
    let mut joints: Vec<RawJoint> = Vec::new();
    let mut seen: std::collections::HashSet<String> = std::collections::HashSet::new();
    // Open `{` of joints; `None` marks an open End Site block.
    let mut stack: Vec<Option<usize>> = Vec::new();
    loop {
        let Some((line, t)) = tok.next() else {
            let msg = match stack.iter().rev().find_map(|s| *s) {
                Some(j) => format!(
                    "unexpected end of file: joint `{}` (line {}) is not closed",
                    joints[j].name, joints[j].line
                ),
                None if joints.is_empty() => "unexpected end of file: no ROOT".to_string(),
                None => "unexpected end of file: expected `MOTION`".to_string(),
            };
            return Err(tok.err(tok.eof_line, msg));
        };
        match t {
            "ROOT" | "JOINT" => {
                if t == "ROOT" && !joints.is_empty() {
                    return Err(tok.err(line, "a second ROOT is not supported"));
                }
                if t == "JOINT" && stack.is_empty() {
                    return Err(tok.err(line, "JOINT outside of the ROOT's braces"));
                }
                if matches!(stack.last(), Some(None)) {
                    return Err(tok.err(line, format!("{t} inside an End Site")));
                }
                let mut name_toks: Vec<&str> = tok.rest_of_line().to_vec();
                let brace_on_line = name_toks.last() == Some(&"{");
                if brace_on_line {
                    name_toks.pop();
                }
                if name_toks.is_empty() {
                    return Err(tok.err(line, format!("{t} without a name")));
                }
                let name = name_toks.join(" ");
                if !seen.insert(name.clone()) {
                    return Err(tok.err(line, format!("duplicate joint name `{name}`")));
                }
                if joints.len() >= crate::limits::MAX_JOINTS {
                    return Err(tok.err(
                        line,
                        format!(
                            "more than {} joints (aagc_data::limits::MAX_JOINTS)",
                            crate::limits::MAX_JOINTS
                        ),
                    ));
                }
                if stack.len() >= crate::limits::MAX_DEPTH {
                    return Err(tok.err(
                        line,
                        format!(
                            "joint `{name}` is nested more than {} levels deep \
                             (aagc_data::limits::MAX_DEPTH)",
                            crate::limits::MAX_DEPTH
                        ),
                    ));
                }
                if !brace_on_line {
                    tok.expect("{")?;
                }
                let parent = stack.last().copied().flatten();
                joints.push(RawJoint {
                    name,
                    parent,
                    offset: None,
                    channels: Vec::new(),
                    end_site: None,
                    line,
                });
                stack.push(Some(joints.len() - 1));
            }
            "End" => {
                let Some(Some(j)) = stack.last().copied() else {
                    return Err(tok.err(line, "End Site outside of a joint"));
                };
                let rest: Vec<&str> = tok.rest_of_line().to_vec();
                let brace_on_line = match rest.as_slice() {
                    ["Site"] => false,
                    ["Site", "{"] => true,
                    _ => return Err(tok.err(line, "expected `End Site`")),
                };
                if !brace_on_line {
                    tok.expect("{")?;
                }
                let (oline, kw) = tok.expect_any("`OFFSET` of the End Site")?;
                if kw != "OFFSET" {
                    return Err(tok.err(oline, format!("expected End Site `OFFSET`, found `{kw}`")));
                }
                let off = read_offset(tok, oline)?;
                tok.expect("}")?;
                if joints[j].end_site.is_some() {
                    return Err(tok.err(
                        line,
                        format!("joint `{}` has a second End Site", joints[j].name),
                    ));
                }
                joints[j].end_site = Some(off);
            }
            "OFFSET" => {
                let Some(Some(j)) = stack.last().copied() else {
                    return Err(tok.err(line, "OFFSET outside of a joint"));
                };
                if joints[j].offset.is_some() {
                    return Err(tok.err(
                        line,
                        format!("joint `{}` has a second OFFSET", joints[j].name),
                    ));
                }
                joints[j].offset = Some(read_offset(tok, line)?);
            }
            "CHANNELS" => {
                let Some(Some(j)) = stack.last().copied() else {
                    return Err(tok.err(line, "CHANNELS outside of a joint"));
                };
                if !joints[j].channels.is_empty() {
                    return Err(tok.err(
                        line,
                        format!("joint `{}` has a second CHANNELS", joints[j].name),
                    ));
                }
                let rest: Vec<&str> = tok.rest_of_line().to_vec();
                let Some((n, names)) = rest.split_first() else {
                    return Err(tok.err(line, "CHANNELS without a count"));
                };
                let n: usize = n.parse().map_err(|_| {
                    tok.err(line, format!("CHANNELS count `{n}` is not an integer"))
                })?;
                if names.len() != n {
                    return Err(tok.err(
                        line,
                        format!(
                            "CHANNELS {n} lists {} channel names on its line",
                            names.len()
                        ),
                    ));
                }
                let mut chans = Vec::with_capacity(n);
                for s in names {
                    let c = Channel::parse(s).ok_or_else(|| {
                        tok.err(
                            line,
                            format!(
                                "unknown channel name `{s}` (expected X/Y/Z followed by \
                                 `position` or `rotation`)"
                            ),
                        )
                    })?;
                    chans.push(c);
                }
                joints[j].channels = chans;
            }
            "}" => {
                let Some(top) = stack.pop() else {
                    return Err(tok.err(line, "unbalanced `}`"));
                };
                if let Some(j) = top
                    && joints[j].offset.is_none()
                {
                    return Err(tok.err(
                        joints[j].line,
                        format!("joint `{}` has no OFFSET", joints[j].name),
                    ));
                }
                if stack.is_empty() {
                    // The root is closed; only `MOTION` may follow.
                    tok.skip_exhausted();
                    if let Some((l, t)) = tok.next() {
                        return Err(tok.err(l, format!("expected `MOTION`, found `{t}`")));
                    }
                    return Ok(joints);
                }
            }
            other => {
                return Err(tok.err(line, format!("unexpected `{other}` in the hierarchy")));
            }
        }
    }
}

/// Parses BVH text; `path` is used for messages only.
///
/// Returns the skeleton (source units and axes), `root_pos: [T]`, `local: [T][J]` and
/// `fps = 1 / Frame Time`; see the module doc for the conventions and the errors.
pub fn parse_bvh(path: &Path, text: &str) -> Result<SourceMotion> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let err = |line: usize, msg: String| DataError::Parse {
        path: path.to_path_buf(),
        line,
        msg,
    };
    let all: Vec<(usize, &str)> = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .collect();
    let last_line = all.len().max(1);
    let motion_at = all
        .iter()
        .position(|(_, l)| l.split_whitespace().next() == Some("MOTION"));
    let hier_end = motion_at.unwrap_or(all.len());
    let mut tok = Tokens {
        path,
        lines: all[..hier_end]
            .iter()
            .map(|(n, l)| (*n, l.split_whitespace().collect()))
            .collect(),
        li: 0,
        ti: 0,
        eof_line: last_line,
    };
    let raw = parse_hierarchy(&mut tok)?;
    let Some(motion_at) = motion_at else {
        return Err(err(
            last_line,
            "unexpected end of file: no MOTION section".into(),
        ));
    };
    let (mline, mtext) = all[motion_at];
    if mtext != "MOTION" {
        return Err(err(
            mline,
            format!("unexpected text after `MOTION`: `{mtext}`"),
        ));
    }

    // Header lines after MOTION.
    let mut rest = all[motion_at + 1..]
        .iter()
        .filter(|(_, l)| !l.is_empty())
        .copied();
    let mut header = |key: &str| -> Result<(usize, &str)> {
        let Some((line, l)) = rest.next() else {
            return Err(err(
                last_line,
                format!("unexpected end of file: expected `{key}`"),
            ));
        };
        match l.strip_prefix(key) {
            Some(v) => Ok((line, v.trim())),
            None => Err(err(line, format!("expected `{key}`, found `{l}`"))),
        }
    };
    let (fline, fval) = header("Frames:")?;
    let n_frames: usize = fval
        .parse()
        .map_err(|_| err(fline, format!("Frames: `{fval}` is not a frame count")))?;
    let (tline, tval) = header("Frame Time:")?;
    let dt = parse_f64(path, tline, tval, "Frame Time")?;
    if dt <= 0.0 {
        return Err(err(tline, format!("Frame Time {dt} is not positive")));
    }
    crate::limits::check_fps(1.0 / dt, &format!("Frame Time {tval} s"))
        .map_err(|m| err(tline, m))?;

    // Channel layout.
    let n_chan: usize = raw.iter().map(|j| j.channels.len()).sum();
    let n_joints = raw.len();
    let offsets: Vec<Vec3> = raw.iter().map(|j| j.offset.unwrap_or_default()).collect();
    // Capacity bounded by the lines present, so a bogus `Frames:` cannot exhaust memory.
    let cap = n_frames.min(all.len());
    crate::limits::check_source_size(cap, n_joints, 1.0 / dt).map_err(|m| err(fline, m))?;
    let mut root_pos = Vec::with_capacity(cap);
    let mut local = Vec::with_capacity(cap);
    // Per non-root joint with position channels: its translation in frame 0 (later frames must
    // match it, see the module doc).
    let mut first_translation: Vec<Option<Vec3>> = vec![None; n_joints];
    // The root's only child, if it has position channels: it may carry the body translation.
    let root_children: Vec<usize> = (0..n_joints)
        .filter(|&j| raw[j].parent == Some(0))
        .collect();
    let carrier = match root_children.as_slice() {
        [c] if raw[*c]
            .channels
            .iter()
            .any(|ch| matches!(ch, Channel::Position(_))) =>
        {
            Some(*c)
        }
        _ => None,
    };
    let mut carrier_varies = false;
    let mut carrier_track: Vec<Vec3> = Vec::with_capacity(if carrier.is_some() { cap } else { 0 });
    let mut values: Vec<f64> = Vec::with_capacity(n_chan);
    let rot_axes: Vec<Vec<Axis>> = raw
        .iter()
        .map(|j| {
            j.channels
                .iter()
                .filter_map(|c| match c {
                    Channel::Rotation(a) => Some(*a),
                    Channel::Position(_) => None,
                })
                .collect()
        })
        .collect();
    let mut angles: Vec<f64> = Vec::with_capacity(8);
    let mut frame_lines = rest;
    for frame in 0..n_frames {
        let Some((line, l)) = frame_lines.next() else {
            return Err(err(
                last_line,
                format!("unexpected end of file: Frames: {n_frames} but only {frame} frame lines"),
            ));
        };
        values.clear();
        for s in l.split_whitespace() {
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => values.push(v),
                _ => {
                    return Err(err(
                        line,
                        format!("frame {frame}: `{s}` is not a finite number"),
                    ));
                }
            }
        }
        if values.len() != n_chan {
            return Err(err(
                line,
                format!(
                    "frame {frame}: expected {n_chan} values (one per channel), found {}",
                    values.len()
                ),
            ));
        }
        let mut k = 0;
        let mut rots = Vec::with_capacity(n_joints);
        let mut root = offsets[0];
        for (j, joint) in raw.iter().enumerate() {
            let mut translation = offsets[j];
            let mut has_pos = false;
            angles.clear();
            for c in &joint.channels {
                let v = values[k];
                k += 1;
                match *c {
                    Channel::Position(a) => {
                        translation[axis_index(a)] = v;
                        has_pos = true;
                    }
                    Channel::Rotation(_) => angles.push(v.to_radians()),
                }
            }
            rots.push(euler_to_matrix(&rot_axes[j], &angles));
            if joint.parent.is_none() {
                root = translation;
            } else if has_pos {
                let is_carrier = carrier == Some(j);
                if is_carrier {
                    carrier_track.push(translation);
                }
                match first_translation[j] {
                    None => first_translation[j] = Some(translation),
                    Some(t0) => {
                        let scale = 1.0 + t0.norm();
                        if (translation - t0).amax() > NON_ROOT_TRANSLATION_REL_TOL * scale {
                            if is_carrier {
                                carrier_varies = true;
                            } else {
                                return Err(DataError::Frame {
                                    path: path.to_path_buf(),
                                    frame,
                                    msg: format!(
                                        "joint `{}`: position channels change between frames \
                                         ({:?} in frame 0, {:?} here); per-frame bone \
                                         translations are supported only on the root and on \
                                         the root's only child",
                                        joint.name,
                                        t0.as_slice(),
                                        translation.as_slice()
                                    ),
                                });
                            }
                        }
                    }
                }
            }
        }
        root_pos.push(root);
        local.push(rots);
    }
    if let Some((line, _)) = frame_lines.next() {
        return Err(err(
            line,
            format!("more frame lines than `Frames: {n_frames}` states"),
        ));
    }

    let mut offsets = offsets;
    for (j, t) in first_translation.iter().enumerate() {
        if let Some(t) = t {
            offsets[j] = *t;
        }
    }
    // A varying translation on the root's only child moves into the root position (module doc).
    if let Some(c) = carrier.filter(|_| carrier_varies) {
        for ((p, rots), t) in root_pos.iter_mut().zip(&local).zip(&carrier_track) {
            *p += rots[0] * t;
        }
        offsets[c] = Vec3::zeros();
    }
    Ok(SourceMotion {
        path: path.to_path_buf(),
        format: "bvh",
        skeleton: SourceSkeleton {
            names: raw.iter().map(|j| j.name.clone()).collect(),
            parents: raw.iter().map(|j| j.parent).collect(),
            offsets,
            end_sites: raw.iter().map(|j| j.end_site).collect(),
        },
        fps: 1.0 / dt,
        root_pos,
        local,
        up: None,
    })
}

/// Largest change of a non-root joint's position channels between frames, relative to
/// `1 + |translation|`, that still counts as constant (text files round to ~6 digits).
const NON_ROOT_TRANSLATION_REL_TOL: f64 = 1e-6;

/// Reads and parses a BVH file (see [`parse_bvh`]); a `.bvh.gz` is gunzipped first.
pub fn read_bvh(path: &Path) -> Result<SourceMotion> {
    let text = crate::source::read_text(path)?;
    parse_bvh(path, &text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::{axis_angle_to_matrix, axis_rotation, is_rotation};
    use aagc_body::{Body, Mat3, Skeleton, fk};

    /// Rotations from text with 4–6 decimals of degrees are rotations to this accuracy.
    const ROT_TOL: f64 = 1e-9;
    /// Frame rates in SOURCES.md are given to 3 decimals; `Frame Time` has 5–7 digits.
    const FPS_TOL: f64 = 1e-3;
    /// momask BVH vs FK of the float32 AIST++ npz: 6-decimal offsets over at most 8 bones
    /// (≤ 4e-6 m) plus float32 axis-angles; SOURCES.md reports 2e-6 m.
    const NPZ_FK_POS_TOL_M: f64 = 1e-5;
    const EXACT_TOL: f64 = 1e-12;

    /// Every BVH in `../shared/data`, with frames and fps as SOURCES.md states them.
    const SHARED_BVH: [(&str, usize, f64); 9] = [
        ("mocap/cmu/131_01.bvh", 994, 120.0),
        ("mocap/cmu/131_02.bvh", 1247, 120.0),
        ("mocap/cmu/131_03.bvh", 1102, 120.0),
        ("mocap/cmu/01_01.bvh", 2752, 120.0),
        ("mocap/cmu/jumping_jacks_cmu.bvh", 125, 30.003),
        ("mocap/fair/dab.bvh", 339, 30.0),
        ("mocap/fair/jumping.bvh", 654, 119.875),
        ("mocap/fair/wave_hello.bvh", 839, 119.875),
        (
            "smpl_motion/momask_template_aistpp_gBR_smpl_skeleton.bvh",
            720,
            59.999,
        ),
    ];

    #[test]
    fn every_shared_bvh_parses_with_the_stated_frames() {
        let Some(dir) = crate::test_data::shared_data() else {
            return;
        };
        // The table covers every BVH under the data directory.
        let mut found = Vec::new();
        let mut stack = vec![dir.clone()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "bvh") {
                    found.push(p.strip_prefix(&dir).unwrap().to_string_lossy().into_owned());
                }
            }
        }
        found.sort();
        let mut listed: Vec<String> = SHARED_BVH.iter().map(|r| r.0.to_string()).collect();
        listed.sort();
        assert_eq!(found, listed, "BVH files under {}", dir.display());

        for (rel, frames, fps) in SHARED_BVH {
            let path = dir.join(rel);
            let m = read_bvh(&path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(m.frames(), frames, "{rel}");
            assert_eq!(m.root_pos.len(), frames, "{rel}");
            assert!((m.fps - fps).abs() < FPS_TOL, "{rel}: fps {}", m.fps);
            // Joint count by an independent scan of the keywords.
            let text = std::fs::read_to_string(&path).unwrap();
            let n_joints = text
                .lines()
                .filter(|l| matches!(l.split_whitespace().next(), Some("ROOT" | "JOINT")))
                .count();
            assert_eq!(m.skeleton.len(), n_joints, "{rel}");
            assert_eq!(m.skeleton.parents[0], None);
            for t in [0, frames / 2, frames - 1] {
                assert_eq!(m.local[t].len(), n_joints);
                for r in &m.local[t] {
                    assert!(is_rotation(r, ROT_TOL), "{rel} frame {t}");
                }
            }
            println!(
                "{rel}: {} joints, {} frames @ {:.4} fps",
                m.skeleton.len(),
                m.frames(),
                m.fps
            );
        }
    }

    /// The channel values of 131_01's last frame appear unchanged (first/last values of the
    /// last line) — a check that no line was skipped or split.
    #[test]
    fn cmu_131_01_first_and_last_values() {
        let Some(dir) = crate::test_data::shared_data() else {
            return;
        };
        let path = dir.join("mocap/cmu/131_01.bvh");
        let m = read_bvh(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let last = text.lines().rev().find(|l| !l.trim().is_empty()).unwrap();
        let vals: Vec<f64> = last
            .split_whitespace()
            .map(|s| s.parse().unwrap())
            .collect();
        let t = m.frames() - 1;
        assert!((m.root_pos[t] - Vec3::new(vals[0], vals[1], vals[2])).amax() < EXACT_TOL);
        // RThumb is the last joint; channels Zrotation Xrotation Yrotation.
        let n = vals.len();
        let want = axis_rotation(Axis::Z, vals[n - 3].to_radians())
            * axis_rotation(Axis::X, vals[n - 2].to_radians())
            * axis_rotation(Axis::Y, vals[n - 1].to_radians());
        let j = m.skeleton.index("RThumb").unwrap();
        assert_eq!(j, m.skeleton.len() - 1);
        assert!((m.local[t][j] - want).amax() < EXACT_TOL);
        assert_eq!(m.frames(), 994);
        // The first frame starts right after `Frame Time:`.
        assert!((m.root_pos[0] - Vec3::new(5.23, 16.9002, -33.8986)).amax() < EXACT_TOL);
    }

    /// FK of the momask BVH equals FK of the AIST++ npz (axis-angle poses, `trans_m`) on the
    /// SMPL neutral skeleton: this fixes the root-position convention and the Euler order.
    #[test]
    fn momask_bvh_matches_fk_of_the_aistpp_npz() {
        let Some(dir) = crate::test_data::shared_data() else {
            return;
        };
        let m = read_bvh(&dir.join("smpl_motion/momask_template_aistpp_gBR_smpl_skeleton.bvh"))
            .unwrap();
        let maps: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("joint_maps.json")).unwrap())
                .unwrap();
        let map = &maps["conventions"]["momask_smpl_bvh"]["map"];
        let file =
            std::fs::File::open(dir.join("smpl_motion/aistpp_gBR_sBM_cAll_d04_mBR0_ch01.npz"))
                .unwrap();
        let mut npz = ndarray_npy::NpzReader::new(file).unwrap();
        let poses: ndarray::Array2<f32> = npz.by_name("smpl_poses").unwrap();
        let trans: ndarray::Array2<f32> = npz.by_name("trans_m").unwrap();
        assert_eq!(poses.nrows(), m.frames());
        let skel = Skeleton::smpl(Body::Neutral);
        let mut worst: f64 = 0.0;
        for t in 0..m.frames() {
            let local: fk::Pose = std::array::from_fn(|j| {
                let v = Vec3::new(
                    poses[[t, 3 * j]] as f64,
                    poses[[t, 3 * j + 1]] as f64,
                    poses[[t, 3 * j + 2]] as f64,
                );
                axis_angle_to_matrix(v)
            });
            let g = fk::local_to_global(&local);
            let pelvis = Vec3::new(
                trans[[t, 0]] as f64,
                trans[[t, 1]] as f64,
                trans[[t, 2]] as f64,
            ) + skel.rest_joints[0];
            let p_npz = fk::joint_positions(&g, pelvis, &skel);
            let p_bvh = m.positions(t);
            for (j, name) in aagc_body::skeleton::JOINT_NAMES.iter().enumerate() {
                let Some(src) = map[*name].as_str() else {
                    continue;
                };
                let k = m.skeleton.index(src).unwrap();
                worst = worst.max((p_bvh[k] - p_npz[j]).amax());
            }
        }
        println!("momask BVH vs AIST++ npz FK: max |Δp| = {worst:.3e} m over 22 joints");
        assert!(
            worst < NPZ_FK_POS_TOL_M,
            "max joint position error {worst} m"
        );
    }

    /// A small file with mixed channel orders, tabs, unindented lines, trailing whitespace,
    /// `{` on the keyword line, a name with a space and constant non-root position channels.
    const SMALL: &str = "HIERARCHY\n\
ROOT Hips\n\
{\n\
\tOFFSET 1.0 2.0 3.0   \n\
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n\
\tJOINT Left Leg {\n\
OFFSET 0.5 -4.0 0.0\n\
CHANNELS 3 Zrotation Xrotation Yrotation\t\n\
\t\tEnd Site\n\
\t\t{\n\
\t\t\tOFFSET 0 -3 1\n\
\t\t}\n\
\t}\n\
  JOINT Spine\n\
  {\n\
    OFFSET 0 3 0\n\
    CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\n\
  }\n\
}\n\
MOTION\n\
Frames: 2\n\
Frame Time: 0.04\n\
10 20 30 90 0 0 30 45 60 0 3.5 0 0 0 90\n\
\n\
-1 -2 -3 0 90 0 0 0 0 0 3.5 0 10 20 30   \n\
\n";

    #[test]
    fn small_file_values() {
        let m = parse_bvh(Path::new("small.bvh"), SMALL).unwrap();
        assert_eq!(m.skeleton.names, ["Hips", "Left Leg", "Spine"]);
        assert_eq!(m.skeleton.parents, [None, Some(0), Some(0)]);
        assert_eq!(
            m.skeleton.end_sites,
            [None, Some(Vec3::new(0.0, -3.0, 1.0)), None]
        );
        // Spine's constant position channels replace its OFFSET.
        assert_eq!(m.skeleton.offsets[2], Vec3::new(0.0, 3.5, 0.0));
        assert_eq!(m.skeleton.offsets[1], Vec3::new(0.5, -4.0, 0.0));
        assert!((m.fps - 25.0).abs() < EXACT_TOL);
        // Root position channels are the world position.
        assert_eq!(
            m.root_pos,
            [Vec3::new(10.0, 20.0, 30.0), Vec3::new(-1.0, -2.0, -3.0)]
        );
        // Frame 0 root: Zrotation 90 maps x to y.
        assert!((m.local[0][0] * Vec3::x() - Vec3::y()).amax() < EXACT_TOL);
        // Frame 1 root: Yrotation 90 maps x to -z.
        assert!((m.local[1][0] * Vec3::x() + Vec3::z()).amax() < EXACT_TOL);
        // Left Leg, listed Z X Y.
        let want = axis_rotation(Axis::Z, 30f64.to_radians())
            * axis_rotation(Axis::X, 45f64.to_radians())
            * axis_rotation(Axis::Y, 60f64.to_radians());
        assert!((m.local[0][1] - want).amax() < EXACT_TOL);
        // Spine, listed Y X Z.
        let want = axis_rotation(Axis::Y, 10f64.to_radians())
            * axis_rotation(Axis::X, 20f64.to_radians())
            * axis_rotation(Axis::Z, 30f64.to_radians());
        assert!((m.local[1][2] - want).amax() < EXACT_TOL);
        assert_eq!(
            m.local[0][2] * Vec3::x(),
            Vec3::x() * 0.0 + m.local[0][2].column(0)
        );
        let p = m.positions(0);
        assert!((p[2] - (p[0] + m.local[0][0] * Vec3::new(0.0, 3.5, 0.0))).amax() < EXACT_TOL);
        assert_eq!(m.up, None);
        assert_eq!(m.format, "bvh");
    }

    #[test]
    fn crlf_and_lf_parse_identically() {
        let path = Path::new("small.bvh");
        let lf = parse_bvh(path, SMALL).unwrap();
        let crlf = parse_bvh(path, &SMALL.replace('\n', "\r\n")).unwrap();
        assert_eq!(lf, crlf);
        // A mix of both, and a BOM, too.
        let mut mixed = String::from("\u{feff}");
        for (i, l) in SMALL.lines().enumerate() {
            mixed.push_str(l);
            mixed.push_str(if i % 2 == 0 { "\r\n" } else { "\n" });
        }
        assert_eq!(lf, parse_bvh(path, &mixed).unwrap());
    }

    #[test]
    fn root_without_position_channels_stays_at_its_offset() {
        let text = "HIERARCHY\nROOT A\n{\nOFFSET 1 2 3\nCHANNELS 1 Yrotation\n}\nMOTION\n\
                    Frames: 1\nFrame Time: 0.5\n90\n";
        let m = parse_bvh(Path::new("a.bvh"), text).unwrap();
        assert_eq!(m.root_pos, [Vec3::new(1.0, 2.0, 3.0)]);
        assert!(
            (m.local[0][0] - axis_rotation(Axis::Y, std::f64::consts::FRAC_PI_2)).amax()
                < EXACT_TOL
        );
        assert!((m.fps - 2.0).abs() < EXACT_TOL);
        let _ = Mat3::identity();
    }

    /// Malformed inputs: (case, text, line, substrings of the message).
    #[test]
    fn malformed_inputs_give_line_numbered_errors() {
        let small_lines: Vec<&str> = SMALL.lines().collect();
        let with_line = |n: usize, new: &str| -> String {
            let mut v: Vec<String> = small_lines.iter().map(|s| s.to_string()).collect();
            v[n - 1] = new.to_string();
            v.join("\n")
        };
        let truncated: String = small_lines[..12].join("\n");
        let no_last_frame: String = small_lines[..24].join("\n");
        let cases: Vec<(&str, String, usize, Vec<&str>)> = vec![
            (
                "too few values",
                with_line(23, "10 20 30 90 0 0 30 45 60 0 3.5 0 0 0"),
                23,
                vec!["frame 0", "expected 15", "found 14"],
            ),
            (
                "too many values on the second frame",
                with_line(25, "1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16"),
                25,
                vec!["frame 1", "expected 15", "found 16"],
            ),
            (
                "not a number",
                with_line(25, "-1 -2 -3 0 x 0 0 0 0 0 3.5 0 10 20 30"),
                25,
                vec!["frame 1", "`x`"],
            ),
            (
                "NaN value",
                with_line(23, "10 20 30 nan 0 0 30 45 60 0 3.5 0 0 0 90"),
                23,
                vec!["frame 0", "nan"],
            ),
            (
                "truncated hierarchy",
                truncated,
                12,
                vec!["end of file", "`Left Leg`", "not closed"],
            ),
            (
                "truncated motion",
                no_last_frame,
                23,
                vec!["end of file", "Frames: 2", "only 1"],
            ),
            (
                "frames larger than present",
                with_line(21, "Frames: 5"),
                25,
                vec!["Frames: 5", "only 2"],
            ),
            (
                "absurd frame count",
                with_line(21, "Frames: 1000000000000"),
                25,
                vec!["Frames: 1000000000000", "only 2"],
            ),
            (
                "frames smaller than present",
                with_line(21, "Frames: 1"),
                25,
                vec!["more frame lines"],
            ),
            (
                "unknown channel",
                with_line(8, "CHANNELS 3 Zrotation Wrotation Yrotation"),
                8,
                vec!["unknown channel", "Wrotation"],
            ),
            (
                "channel count",
                with_line(8, "CHANNELS 4 Zrotation Xrotation Yrotation"),
                8,
                vec!["CHANNELS 4", "3 channel names"],
            ),
            (
                "short offset",
                with_line(7, "OFFSET 0.5 -4.0"),
                7,
                vec!["OFFSET", "found 2"],
            ),
            (
                "bad offset",
                with_line(7, "OFFSET 0.5 -4.0 abc"),
                7,
                vec!["OFFSET", "`abc`"],
            ),
            (
                "unknown keyword",
                with_line(7, "OFSET 0.5 -4.0 0"),
                7,
                vec!["OFSET"],
            ),
            (
                "zero frame time",
                with_line(22, "Frame Time: 0"),
                22,
                vec!["not positive"],
            ),
            (
                "bad frames",
                with_line(21, "Frames: two"),
                21,
                vec!["Frames", "two"],
            ),
            (
                "missing frames line",
                with_line(21, "Frame Time: 0.04"),
                21,
                vec!["expected `Frames:`"],
            ),
            (
                "no hierarchy keyword",
                with_line(1, "HIERARCHIE"),
                1,
                vec!["HIERARCHY"],
            ),
            (
                "extra closing brace",
                with_line(20, "}"),
                20,
                vec!["expected `MOTION`"],
            ),
            (
                "second root",
                with_line(14, "ROOT Spine"),
                14,
                vec!["second ROOT"],
            ),
            (
                "duplicate name",
                with_line(14, "JOINT Hips"),
                14,
                vec!["duplicate", "Hips"],
            ),
            (
                "missing offset",
                with_line(16, "    CHANNELS 0"),
                14,
                vec!["Spine", "no OFFSET"],
            ),
            ("empty file", String::new(), 1, vec!["end of file"]),
            (
                "no motion",
                small_lines[..19].join("\n"),
                19,
                vec!["no MOTION"],
            ),
        ];
        for (case, text, line, parts) in cases {
            match parse_bvh(Path::new("bad.bvh"), &text) {
                Err(DataError::Parse { path, line: l, msg }) => {
                    assert_eq!(path, Path::new("bad.bvh"), "{case}");
                    assert_eq!(l, line, "{case}: {msg}");
                    for p in parts {
                        assert!(msg.contains(p), "{case}: `{msg}` lacks `{p}`");
                    }
                }
                other => panic!("{case}: expected a parse error, got {other:?}"),
            }
        }
    }

    #[test]
    fn varying_non_root_translation_is_a_frame_error() {
        let text = SMALL.replace(
            "-1 -2 -3 0 90 0 0 0 0 0 3.5 0",
            "-1 -2 -3 0 90 0 0 0 0 0 3.9 0",
        );
        match parse_bvh(Path::new("t.bvh"), &text) {
            Err(DataError::Frame { frame, msg, .. }) => {
                assert_eq!(frame, 1);
                assert!(msg.contains("Spine"), "{msg}");
            }
            other => panic!("expected a frame error, got {other:?}"),
        }
    }

    /// Bandai-Namco layout: six channels on every joint; the container root `joint_Root` has one
    /// child `Hips` whose position channels carry the body translation; the other joints'
    /// position channels repeat their offsets.
    const ROOT_CHILD_CARRIES: &str = "HIERARCHY\nROOT joint_Root\n{\nOFFSET 0 0 0\n\
        CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\
        JOINT Hips\n{\nOFFSET 0.8 93.9 -452.2\n\
        CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\
        JOINT Spine\n{\nOFFSET 15.7 0 0\n\
        CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\
        End Site\n{\nOFFSET 0 0 0\n}\n}\n}\n}\nMOTION\nFrames: 3\nFrame Time: 0.0333333\n\
        0 0 0 0 0 0 -1.7 90.2 -407.1 90 0 0 15.7 0 0 0 0 0\n\
        0 0 5 0 0 0 -1.5 90.7 -404.1 90 0 0 15.7 0 0 0 0 0\n\
        1 2 3 0 0 90 -1.2 90.9 -401.0 90 0 0 15.7 0 0 10 0 0\n";

    #[test]
    fn a_varying_translation_of_the_roots_only_child_moves_into_the_root() {
        let m = parse_bvh(Path::new("bandai.bvh"), ROOT_CHILD_CARRIES).unwrap();
        assert_eq!(m.skeleton.offsets[1], Vec3::zeros());
        assert_eq!(m.skeleton.offsets[2], Vec3::new(15.7, 0.0, 0.0));
        // World positions as the file defines them: p_hips = p_root + R_root · t_hips (frame 2:
        // the root turns 90° about +Y, x → −z), p_spine = p_hips + R_hips · (15.7, 0, 0) with
        // R_hips = R_root · Rz(90°) (x → y).
        let ry = Mat3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0);
        let want_hips = [
            Vec3::new(-1.7, 90.2, -407.1),
            Vec3::new(-1.5, 90.7, -399.1),
            Vec3::new(1.0, 2.0, 3.0) + ry * Vec3::new(-1.2, 90.9, -401.0),
        ];
        let roots = [Mat3::identity(), Mat3::identity(), ry];
        for t in 0..3 {
            let p = m.positions(t);
            assert!((p[1] - want_hips[t]).amax() < 1e-9, "frame {t}: {}", p[1]);
            let spine = want_hips[t] + roots[t] * Vec3::new(0.0, 15.7, 0.0);
            assert!((p[2] - spine).amax() < 1e-9, "frame {t}: {}", p[2]);
            assert!((m.root_pos[t] - want_hips[t]).amax() < 1e-9, "frame {t}");
        }
        // The same change one joint deeper (Spine, not the root's child) is still an error.
        let deep = ROOT_CHILD_CARRIES.replace("15.7 0 0 10 0 0", "16.7 0 0 10 0 0");
        match parse_bvh(Path::new("bandai.bvh"), &deep) {
            Err(DataError::Frame { frame, msg, .. }) => {
                assert_eq!(frame, 2);
                assert!(msg.contains("`Spine`"), "{msg}");
            }
            other => panic!("expected a frame error, got {other:?}"),
        }
        // A root with two children: neither may carry a varying translation.
        let two = ROOT_CHILD_CARRIES.replacen(
            "JOINT Hips",
            "JOINT Other\n{\nOFFSET 0 0 0\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\nJOINT Hips",
            1,
        );
        match parse_bvh(Path::new("two.bvh"), &two) {
            Err(DataError::Frame { frame, msg, .. }) => {
                assert_eq!(frame, 1);
                assert!(msg.contains("`Hips`"), "{msg}");
            }
            other => panic!("expected a frame error, got {other:?}"),
        }
    }

    #[test]
    fn missing_file_is_an_io_error_naming_it() {
        let e = read_bvh(Path::new("/nonexistent/x.bvh")).unwrap_err();
        assert!(matches!(e, DataError::Io { .. }));
        assert!(e.to_string().contains("/nonexistent/x.bvh"));
    }
}
