//! CMU ASF/AMC reader: an Acclaim skeleton (`.asf`) and motion (`.amc`) into a [`SourceMotion`].
//!
//! # What is read
//! * ASF: `:units` (`mass`, `length`, `angle deg|rad`), `:root` (`order`, `axis`, `position`,
//!   `orientation`), `:bonedata` (`begin`/`end` blocks with `id`, `name`, `direction`, `length`,
//!   `axis ax ay az ORDER`, `dof`, `limits`, `bodymass`, `cofmass`) and `:hierarchy`
//!   (`begin`/`end`, lines `parent child child …`). `:version`, `:name`, `:documentation` and
//!   unknown `:sections` are skipped; they carry no kinematics.
//! * AMC: header keywords (`:FULLY-SPECIFIED`, `:DEGREES`, `:RADIANS`), then per frame a line with
//!   the frame number followed by `bonename v1 v2 …` lines, values in the bone's `dof` order (the
//!   root's in its `order`). Frame numbers must count up by one. Every bone with dofs must appear
//!   exactly once per frame (bones in any order).
//! * Comments (`#` to the end of the line), CRLF line ends and any indentation are accepted.
//!
//! # Conventions (the standard ones of the CMU viewer and of CalciferZh's AMCParser)
//! * Euler angles: the ASF `axis` order and the `dof` order list the first-applied rotation
//!   first, about fixed axes: `axis … XYZ` means `C = Rz(az) · Ry(ay) · Rx(ax)`; dofs `rx ry rz`
//!   with values `(a, b, c)` mean `M = Rz(c) · Ry(b) · Rx(a)`. Missing dofs are zero.
//! * A bone's global rotation is `G_b = G_parent · C_b · M_b · C_b⁻¹`; its start is the parent
//!   bone's end and its end is `start + length · G_b · direction`. The root uses its
//!   `orientation` (in its `axis` order) as `C` and the rotation channels of its `order` as `M`.
//!   The AMC root translation is the root position; the ASF root `position` is added to it (it is
//!   `0 0 0` in every CMU file, and is the rest position of the root joint).
//! * Checked, not assumed: CMU 01_01 read from this ASF/AMC and from the cgspeed BVH of the same
//!   take (an independent Euler convention) gives the same global rotations within 3.1e-4° and
//!   joint positions within 5.2e-6 m over all 2751 frames (`tests/tests/cross_cmu_asf_bvh.rs`).
//! * Bone `direction`s are normalised (CMU's are unit vectors already); a zero one is an error.
//! * Bone translation dofs (`tx ty tz l`) are not supported and are an error.
//!
//! # The source motion
//! Joints are the ASF bones **located at their start points**: joint `root` (at the root
//! position) then one joint per bone, in depth-first hierarchy order (children in the order the
//! `:hierarchy` lists them). Joint `b`'s parent is its hierarchy parent; its offset is the parent
//! bone's `direction · length` (zero for the root's children; the root's offset is the ASF root
//! `position`). The local rotation of joint `b` is `C_b · M_b · C_b⁻¹`, so global rotations map the
//! rest pose (all dofs zero, bones along their ASF `direction`s, world-aligned) to the frame's
//! pose. Leaf bones carry an end site `direction · length`.
//!
//! Units stay those of the file: ASF lengths and AMC translations are in the ASF length unit
//! (CMU: `length 0.45`, i.e. 1 unit = 1/0.45 inch = 0.056444 m); the retargeter converts through
//! its joint map. Axes are the file's, which for CMU are +Y up, so `up = Some(UpAxis::Y)`. AMC
//! files do not state a frame rate; CMU captured at 120 Hz, so `fps` is [`CMU_FPS`].

use crate::{DataError, Result, SourceMotion, SourceSkeleton, UpAxis};
use aagc_body::rotation::{Axis, euler_to_matrix};
use aagc_body::{Mat3, Vec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Frame rate given to AMC motions (the format does not state one; CMU captured at 120 Hz).
pub const CMU_FPS: f64 = 120.0;

/// Name of the root joint in the source skeleton.
pub const ROOT_NAME: &str = "root";

/// Reads a skeleton (`.asf`) and a motion (`.amc`) into a source motion whose joints are the ASF
/// bones located at their start points, with world-aligned rest frames (see the module doc).
/// Source length units, file axes (`up = Y`), [`CMU_FPS`] frames per second. Either file may be
/// gzip-compressed (`.asf.gz`, `.amc.gz`; [`crate::source::read_text`]).
pub fn read_asf_amc(asf: &Path, amc: &Path) -> Result<SourceMotion> {
    let asf_text = crate::source::read_text(asf)?;
    let amc_text = crate::source::read_text(amc)?;
    parse_asf_amc(asf, &asf_text, amc, &amc_text)
}

/// Parses ASF and AMC text (as [`read_asf_amc`]); the paths are used for messages and for
/// [`SourceMotion::path`] (the AMC path).
pub fn parse_asf_amc(
    asf_path: &Path,
    asf_text: &str,
    amc_path: &Path,
    amc_text: &str,
) -> Result<SourceMotion> {
    let asf = parse_asf(asf_path, asf_text)?;
    let (root_pos, local) = parse_amc(amc_path, amc_text, &asf)?;
    Ok(SourceMotion {
        path: amc_path.to_path_buf(),
        format: "asf/amc",
        skeleton: asf.skeleton(),
        fps: CMU_FPS,
        root_pos,
        local,
        up: Some(UpAxis::Y),
    })
}

/// The skeleton file for a motion file: in the AMC's folder, `<subject>.asf` when the AMC stem is
/// `<subject>_<trial>` (extension compared case-insensitively), else the only `.asf` there, else
/// `None`. A trailing `.gz` is looked through on both sides ([`crate::source::motion_stem`]):
/// `02_01.amc.gz` pairs with `02.asf.gz` or `02.asf` (the first by name when both exist).
pub fn find_asf_for_amc(amc: &Path) -> Option<PathBuf> {
    let dir = match amc.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let stem = crate::source::motion_stem(amc)?;
    let mut asfs: Vec<PathBuf> = std::fs::read_dir(&dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && crate::source::motion_extension(p) == "asf")
        .collect();
    asfs.sort();
    if let Some((subject, _trial)) = stem.rsplit_once('_') {
        let hit = asfs
            .iter()
            .find(|p| crate::source::motion_stem(p).as_deref() == Some(subject));
        if let Some(p) = hit {
            return Some(p.clone());
        }
    }
    if asfs.len() == 1 { asfs.pop() } else { None }
}

// ---------------------------------------------------------------------------------------------
// Tokens

/// One non-empty line: 1-based line number and its whitespace-separated tokens (comments cut).
type Line<'a> = (usize, Vec<&'a str>);

fn tokenize(text: &str) -> Vec<Line<'_>> {
    text.lines()
        .enumerate()
        .filter_map(|(i, l)| {
            let l = l.split('#').next().unwrap_or("");
            let t: Vec<&str> = l.split_whitespace().collect();
            (!t.is_empty()).then_some((i + 1, t))
        })
        .collect()
}

fn parse_err(path: &Path, line: usize, msg: impl Into<String>) -> DataError {
    DataError::Parse {
        path: path.to_path_buf(),
        line,
        msg: msg.into(),
    }
}

fn number(path: &Path, line: usize, tok: &str, what: &str) -> Result<f64> {
    match tok.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(parse_err(
            path,
            line,
            format!("{what}: `{tok}` is not a finite number"),
        )),
    }
}

/// Exactly `n` numbers after the keyword `t[0]`.
fn numbers<const N: usize>(path: &Path, line: usize, t: &[&str]) -> Result<[f64; N]> {
    if t.len() != N + 1 {
        return Err(parse_err(
            path,
            line,
            format!("`{}` takes {N} value(s), found {}", t[0], t.len() - 1),
        ));
    }
    let mut out = [0.0; N];
    for (o, tok) in out.iter_mut().zip(&t[1..]) {
        *o = number(path, line, tok, t[0])?;
    }
    Ok(out)
}

fn axis_of(c: char) -> Option<Axis> {
    match c.to_ascii_lowercase() {
        'x' => Some(Axis::X),
        'y' => Some(Axis::Y),
        'z' => Some(Axis::Z),
        _ => None,
    }
}

fn axis_index(a: Axis) -> usize {
    match a {
        Axis::X => 0,
        Axis::Y => 1,
        Axis::Z => 2,
    }
}

/// An Euler order token such as `XYZ` (three distinct axes, first-applied first).
fn euler_order(path: &Path, line: usize, tok: &str) -> Result<[Axis; 3]> {
    let axes: Vec<Axis> = tok.chars().filter_map(axis_of).collect();
    let ok = tok.chars().count() == 3
        && axes.len() == 3
        && axes[0] != axes[1]
        && axes[1] != axes[2]
        && axes[0] != axes[2];
    if !ok {
        return Err(parse_err(
            path,
            line,
            format!("`{tok}` is not a rotation order (a permutation of XYZ)"),
        ));
    }
    Ok([axes[0], axes[1], axes[2]])
}

/// Rotations about fixed axes, `axes[0]` applied first: `R = R_{a_n}(θ_n) ⋯ R_{a_0}(θ_0)`.
/// Angles in radians.
fn fixed_axes_rotation(axes: &[Axis], angles: &[f64]) -> Mat3 {
    let rev_axes: Vec<Axis> = axes.iter().rev().copied().collect();
    let rev_angles: Vec<f64> = angles.iter().rev().copied().collect();
    euler_to_matrix(&rev_axes, &rev_angles)
}

/// `axis ax ay az ORDER` (angles given for x, y, z) as a rotation; angles already in radians.
fn axis_frame(order: [Axis; 3], xyz: [f64; 3]) -> Mat3 {
    let angles: Vec<f64> = order.iter().map(|a| xyz[axis_index(*a)]).collect();
    fixed_axes_rotation(&order, &angles)
}

// ---------------------------------------------------------------------------------------------
// ASF

/// A root channel of the AMC (`TX … RZ`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Channel {
    Translate(Axis),
    Rotate(Axis),
}

#[derive(Debug)]
struct Bone {
    name: String,
    line: usize,
    direction: Vec3,
    length: f64,
    /// `axis` angles in file angle units and their order.
    axis: ([f64; 3], [Axis; 3]),
    dofs: Vec<Axis>,
}

#[derive(Debug)]
struct Root {
    channels: Vec<Channel>,
    order: [Axis; 3],
    orientation: [f64; 3],
    position: Vec3,
}

/// A parsed skeleton: bones in joint order (joint `j > 0` is `bones[j - 1]`).
#[derive(Debug)]
struct Asf {
    root: Root,
    root_c: Mat3,
    bones: Vec<Bone>,
    bone_c: Vec<Mat3>,
    parents: Vec<Option<usize>>,
    leaf: Vec<bool>,
    /// Radians per file angle unit.
    angle_scale: f64,
}

impl Asf {
    fn skeleton(&self) -> SourceSkeleton {
        let mut names = vec![ROOT_NAME.to_string()];
        let mut offsets = vec![self.root.position];
        let mut end_sites = vec![None];
        for (b, bone) in self.bones.iter().enumerate() {
            names.push(bone.name.clone());
            let off = match self.parents[b + 1] {
                Some(0) | None => Vec3::zeros(),
                Some(p) => self.bones[p - 1].direction * self.bones[p - 1].length,
            };
            offsets.push(off);
            end_sites.push(self.leaf[b + 1].then(|| bone.direction * bone.length));
        }
        SourceSkeleton {
            names,
            parents: self.parents.clone(),
            offsets,
            end_sites,
        }
    }
}

fn is_section(t: &[&str]) -> bool {
    t[0].starts_with(':')
}

fn parse_asf(path: &Path, text: &str) -> Result<Asf> {
    let lines = tokenize(text);
    let mut i = 0;
    let mut angle_scale = 1f64.to_radians();
    let mut root: Option<Root> = None;
    let mut bones: Vec<Bone> = Vec::new();
    let mut hierarchy: Option<Vec<Line<'_>>> = None;
    while i < lines.len() {
        let (ln, t) = &lines[i];
        let ln = *ln;
        if !is_section(t) {
            return Err(parse_err(
                path,
                ln,
                format!("expected a `:section` keyword, found `{}`", t[0]),
            ));
        }
        let kw = t[0].to_ascii_lowercase();
        i += 1;
        let body_end = lines[i..]
            .iter()
            .position(|(_, t)| is_section(t))
            .map_or(lines.len(), |k| i + k);
        let body = &lines[i..body_end];
        i = body_end;
        match kw.as_str() {
            ":units" => {
                for (ln, t) in body {
                    if t.len() != 2 {
                        return Err(parse_err(path, *ln, "a unit line is `key value`"));
                    }
                    match t[0] {
                        "mass" | "length" => {
                            let v = number(path, *ln, t[1], t[0])?;
                            if v <= 0.0 {
                                return Err(parse_err(
                                    path,
                                    *ln,
                                    format!("`{}` must be positive", t[0]),
                                ));
                            }
                        }
                        "angle" => {
                            angle_scale = match t[1].to_ascii_lowercase().as_str() {
                                "deg" | "degree" | "degrees" => 1f64.to_radians(),
                                "rad" | "radian" | "radians" => 1.0,
                                u => {
                                    return Err(parse_err(
                                        path,
                                        *ln,
                                        format!("unknown angle unit `{u}`"),
                                    ));
                                }
                            }
                        }
                        k => return Err(parse_err(path, *ln, format!("unknown unit `{k}`"))),
                    }
                }
            }
            ":root" => {
                if root.is_some() {
                    return Err(parse_err(path, ln, "a second `:root` section"));
                }
                root = Some(parse_root(path, ln, body)?);
            }
            ":bonedata" => parse_bonedata(path, body, &mut bones)?,
            ":hierarchy" => {
                if hierarchy.is_some() {
                    return Err(parse_err(path, ln, "a second `:hierarchy` section"));
                }
                hierarchy = Some(body.to_vec());
            }
            // `:version`, `:name`, `:documentation`, `:skin` and others carry no kinematics.
            _ => {}
        }
    }
    let root = root.ok_or_else(|| DataError::invalid(path, "no `:root` section"))?;
    if bones.is_empty() {
        return Err(DataError::invalid(path, "no bones in `:bonedata`"));
    }
    let hierarchy = hierarchy.ok_or_else(|| DataError::invalid(path, "no `:hierarchy` section"))?;
    build_asf(path, root, bones, &hierarchy, angle_scale)
}

fn parse_root(path: &Path, line: usize, body: &[Line<'_>]) -> Result<Root> {
    let mut channels: Option<Vec<Channel>> = None;
    let mut order = [Axis::X, Axis::Y, Axis::Z];
    let mut orientation = [0.0; 3];
    let mut position = Vec3::zeros();
    for (ln, t) in body {
        let ln = *ln;
        match t[0] {
            "order" => {
                let mut ch = Vec::new();
                for tok in &t[1..] {
                    let u = tok.to_ascii_uppercase();
                    let mut cs = u.chars();
                    let (kind, ax) = (cs.next(), cs.next().and_then(axis_of));
                    let c = match (kind, ax, cs.next()) {
                        (Some('T'), Some(a), None) => Channel::Translate(a),
                        (Some('R'), Some(a), None) => Channel::Rotate(a),
                        _ => {
                            return Err(parse_err(
                                path,
                                ln,
                                format!("unknown root channel `{tok}`"),
                            ));
                        }
                    };
                    if ch.contains(&c) {
                        return Err(parse_err(path, ln, format!("root channel `{tok}` twice")));
                    }
                    ch.push(c);
                }
                channels = Some(ch);
            }
            "axis" => {
                if t.len() != 2 {
                    return Err(parse_err(path, ln, "`axis` takes one order, e.g. `XYZ`"));
                }
                order = euler_order(path, ln, t[1])?;
            }
            "position" => position = Vec3::from(numbers::<3>(path, ln, t)?),
            "orientation" => orientation = numbers::<3>(path, ln, t)?,
            k => return Err(parse_err(path, ln, format!("unknown `:root` field `{k}`"))),
        }
    }
    let channels = channels.ok_or_else(|| parse_err(path, line, "`:root` has no `order` line"))?;
    Ok(Root {
        channels,
        order,
        orientation,
        position,
    })
}

fn parse_bonedata(path: &Path, body: &[Line<'_>], bones: &mut Vec<Bone>) -> Result<()> {
    let mut seen: std::collections::HashSet<String> =
        bones.iter().map(|b| b.name.clone()).collect();
    let mut k = 0;
    while k < body.len() {
        let (ln, t) = &body[k];
        if t[0] != "begin" || t.len() != 1 {
            return Err(parse_err(
                path,
                *ln,
                format!("expected `begin` of a bone, found `{}`", t.join(" ")),
            ));
        }
        let begin = *ln;
        let Some(len) = body[k + 1..].iter().position(|(_, t)| t[0] == "end") else {
            return Err(parse_err(
                path,
                begin,
                "bone block has no `end` before the next section",
            ));
        };
        let bone = parse_bone(path, begin, &body[k + 1..k + 1 + len])?;
        if bones.len() >= crate::limits::MAX_JOINTS {
            return Err(parse_err(
                path,
                bone.line,
                format!(
                    "more than {} bones (aagc_data::limits::MAX_JOINTS)",
                    crate::limits::MAX_JOINTS
                ),
            ));
        }
        if bone.name == ROOT_NAME || !seen.insert(bone.name.clone()) {
            return Err(parse_err(
                path,
                bone.line,
                format!("bone name `{}` is used twice", bone.name),
            ));
        }
        bones.push(bone);
        k += len + 2;
    }
    Ok(())
}

fn parse_bone(path: &Path, begin: usize, body: &[Line<'_>]) -> Result<Bone> {
    let mut name: Option<(usize, String)> = None;
    let mut direction: Option<Vec3> = None;
    let mut length: Option<f64> = None;
    let mut axis = ([0.0; 3], [Axis::X, Axis::Y, Axis::Z]);
    let mut dofs: Vec<Axis> = Vec::new();
    for (ln, t) in body {
        let ln = *ln;
        match t[0] {
            "id" | "bodymass" | "cofmass" => {}
            // Limits are not enforced; their continuation lines start with `(`.
            "limits" => {}
            s if s.starts_with('(') => {}
            "name" => {
                if t.len() != 2 {
                    return Err(parse_err(path, ln, "`name` takes one word"));
                }
                name = Some((ln, t[1].to_string()));
            }
            "direction" => {
                let d = Vec3::from(numbers::<3>(path, ln, t)?);
                let Some(u) = d.try_normalize(1e-12) else {
                    return Err(parse_err(path, ln, "bone direction is zero"));
                };
                direction = Some(u);
            }
            "length" => {
                let [l] = numbers::<1>(path, ln, t)?;
                if l < 0.0 {
                    return Err(parse_err(path, ln, "bone length is negative"));
                }
                length = Some(l);
            }
            "axis" => {
                if t.len() != 5 {
                    return Err(parse_err(path, ln, "`axis` is `ax ay az ORDER`"));
                }
                let mut a = [0.0; 3];
                for (o, tok) in a.iter_mut().zip(&t[1..4]) {
                    *o = number(path, ln, tok, "axis")?;
                }
                axis = (a, euler_order(path, ln, t[4])?);
            }
            "dof" => {
                for tok in &t[1..] {
                    let d = match tok.to_ascii_lowercase().as_str() {
                        "rx" => Axis::X,
                        "ry" => Axis::Y,
                        "rz" => Axis::Z,
                        "tx" | "ty" | "tz" | "l" => {
                            return Err(parse_err(
                                path,
                                ln,
                                format!("bone translation dof `{tok}` is not supported"),
                            ));
                        }
                        _ => return Err(parse_err(path, ln, format!("unknown dof `{tok}`"))),
                    };
                    if dofs.contains(&d) {
                        return Err(parse_err(path, ln, format!("dof `{tok}` twice")));
                    }
                    dofs.push(d);
                }
            }
            k => return Err(parse_err(path, ln, format!("unknown bone field `{k}`"))),
        }
    }
    let (line, name) = name.ok_or_else(|| parse_err(path, begin, "bone has no `name`"))?;
    let direction = direction
        .ok_or_else(|| parse_err(path, begin, format!("bone `{name}` has no `direction`")))?;
    let length =
        length.ok_or_else(|| parse_err(path, begin, format!("bone `{name}` has no `length`")))?;
    Ok(Bone {
        name,
        line,
        direction,
        length,
        axis,
        dofs,
    })
}

fn build_asf(
    path: &Path,
    root: Root,
    bones: Vec<Bone>,
    hierarchy: &[Line<'_>],
    angle_scale: f64,
) -> Result<Asf> {
    // Index 0 = root, i + 1 = bones[i] (file order).
    let index: HashMap<&str, usize> = std::iter::once((ROOT_NAME, 0))
        .chain(
            bones
                .iter()
                .enumerate()
                .map(|(i, b)| (b.name.as_str(), i + 1)),
        )
        .collect();
    let n = bones.len() + 1;
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut has_parent = vec![false; n];
    let Some(((first_ln, first), rest)) = hierarchy.split_first() else {
        return Err(DataError::invalid(path, "`:hierarchy` is empty"));
    };
    if first.len() != 1 || first[0] != "begin" {
        return Err(parse_err(
            path,
            *first_ln,
            "`:hierarchy` must start with `begin`",
        ));
    }
    let mut ended = false;
    for (ln, t) in rest {
        if ended {
            return Err(parse_err(path, *ln, "text after the hierarchy's `end`"));
        }
        if t[0] == "end" {
            ended = true;
            continue;
        }
        let lookup = |name: &str| {
            index.get(name).copied().ok_or_else(|| {
                parse_err(path, *ln, format!("hierarchy names unknown bone `{name}`"))
            })
        };
        let p = lookup(t[0])?;
        for c in &t[1..] {
            let c = lookup(c)?;
            if c == 0 {
                return Err(parse_err(path, *ln, "the root cannot be a child"));
            }
            if has_parent[c] {
                return Err(parse_err(
                    path,
                    *ln,
                    format!("bone `{}` has a second parent", bones[c - 1].name),
                ));
            }
            has_parent[c] = true;
            children[p].push(c);
        }
    }
    if !ended {
        return Err(DataError::invalid(path, "`:hierarchy` has no `end`"));
    }
    // Depth-first order from the root, children in listed order.
    let mut order: Vec<usize> = Vec::with_capacity(n);
    let mut parent_of: Vec<Option<usize>> = vec![None; n];
    let mut stack = vec![0usize];
    while let Some(j) = stack.pop() {
        order.push(j);
        for &c in children[j].iter().rev() {
            parent_of[c] = Some(j);
            stack.push(c);
        }
    }
    if order.len() != n {
        let mut reached = vec![false; n];
        for &j in &order {
            reached[j] = true;
        }
        let missing: Vec<&str> = (1..n)
            .filter(|&j| !reached[j])
            .map(|j| bones[j - 1].name.as_str())
            .collect();
        return Err(DataError::invalid(
            path,
            format!(
                "bones not connected to the root in `:hierarchy`: {}",
                missing.join(", ")
            ),
        ));
    }
    let mut new_index = vec![0usize; n];
    for (k, &j) in order.iter().enumerate() {
        new_index[j] = k;
    }
    let parents: Vec<Option<usize>> = order
        .iter()
        .map(|&j| parent_of[j].map(|p| new_index[p]))
        .collect();
    // Depth of each joint (parents come first in depth-first order).
    let mut depth = vec![0usize; n];
    for (k, p) in parents.iter().enumerate() {
        if let Some(p) = p {
            depth[k] = depth[*p] + 1;
            if depth[k] > crate::limits::MAX_DEPTH {
                return Err(DataError::invalid(
                    path,
                    format!(
                        "`:hierarchy` nests bones more than {} levels deep \
                         (aagc_data::limits::MAX_DEPTH)",
                        crate::limits::MAX_DEPTH
                    ),
                ));
            }
        }
    }
    let leaf: Vec<bool> = order.iter().map(|&j| children[j].is_empty()).collect();
    let mut slots: Vec<Option<Bone>> = bones.into_iter().map(Some).collect();
    let bones: Vec<Bone> = order[1..]
        .iter()
        .map(|&j| slots[j - 1].take().expect("each bone is visited once"))
        .collect();
    let scaled = |a: [f64; 3]| a.map(|v| v * angle_scale);
    let root_c = axis_frame(root.order, scaled(root.orientation));
    let bone_c = bones
        .iter()
        .map(|b| axis_frame(b.axis.1, scaled(b.axis.0)))
        .collect();
    Ok(Asf {
        root,
        root_c,
        bones,
        bone_c,
        parents,
        leaf,
        angle_scale,
    })
}

// ---------------------------------------------------------------------------------------------
// AMC

/// Per-frame root positions `[T]` and local rotations `[T][J]` (joint order of `asf`).
type AmcFrames = (Vec<Vec3>, Vec<Vec<Mat3>>);

struct Frame {
    number: u64,
    line: usize,
    root_pos: Vec3,
    local: Vec<Mat3>,
    seen: Vec<bool>,
}

fn parse_amc(path: &Path, text: &str, asf: &Asf) -> Result<AmcFrames> {
    let joints = asf.bones.len() + 1;
    let index: HashMap<&str, usize> = std::iter::once((ROOT_NAME, 0))
        .chain(
            asf.bones
                .iter()
                .enumerate()
                .map(|(i, b)| (b.name.as_str(), i + 1)),
        )
        .collect();
    let expected = |j: usize| {
        if j == 0 {
            asf.root.channels.len()
        } else {
            asf.bones[j - 1].dofs.len()
        }
    };
    let mut angle_scale = asf.angle_scale;
    let mut root_pos: Vec<Vec3> = Vec::new();
    let mut local: Vec<Vec<Mat3>> = Vec::new();
    let mut frame: Option<Frame> = None;
    let finish = |f: Frame, root_pos: &mut Vec<Vec3>, local: &mut Vec<Vec<Mat3>>| -> Result<()> {
        let missing: Vec<&str> = (0..joints)
            .filter(|&j| !f.seen[j] && expected(j) > 0)
            .map(|j| {
                if j == 0 {
                    ROOT_NAME
                } else {
                    asf.bones[j - 1].name.as_str()
                }
            })
            .collect();
        if !missing.is_empty() {
            return Err(parse_err(
                path,
                f.line,
                format!(
                    "frame {} is truncated: no values for {}",
                    f.number,
                    missing.join(", ")
                ),
            ));
        }
        crate::limits::check_source_size(local.len() + 1, joints, CMU_FPS)
            .map_err(|m| parse_err(path, f.line, m))?;
        root_pos.push(f.root_pos);
        local.push(f.local);
        Ok(())
    };
    let mut vals: Vec<f64> = Vec::with_capacity(6);
    for (ln, t) in tokenize(text) {
        if t[0].starts_with(':') {
            if frame.is_some() || !local.is_empty() {
                return Err(parse_err(
                    path,
                    ln,
                    format!("header keyword `{}` after the first frame", t[0]),
                ));
            }
            match t[0].to_ascii_uppercase().as_str() {
                ":FULLY-SPECIFIED" => {}
                ":DEGREES" => angle_scale = 1f64.to_radians(),
                ":RADIANS" => angle_scale = 1.0,
                k => return Err(parse_err(path, ln, format!("unknown AMC keyword `{k}`"))),
            }
            continue;
        }
        if t.len() == 1 && t[0].bytes().all(|b| b.is_ascii_digit()) {
            let number: u64 = t[0]
                .parse()
                .map_err(|_| parse_err(path, ln, format!("bad frame number `{}`", t[0])))?;
            if let Some(prev) = frame.take() {
                if number != prev.number + 1 {
                    return Err(parse_err(
                        path,
                        ln,
                        format!("frame number {number} follows {}", prev.number),
                    ));
                }
                finish(prev, &mut root_pos, &mut local)?;
            }
            frame = Some(Frame {
                number,
                line: ln,
                root_pos: asf.root.position,
                local: vec![Mat3::identity(); joints],
                seen: vec![false; joints],
            });
            continue;
        }
        let Some(f) = frame.as_mut() else {
            return Err(parse_err(
                path,
                ln,
                format!("`{}` before the first frame number", t[0]),
            ));
        };
        let Some(&j) = index.get(t[0]) else {
            return Err(parse_err(
                path,
                ln,
                format!("bone `{}` is not in the skeleton", t[0]),
            ));
        };
        if f.seen[j] {
            return Err(parse_err(
                path,
                ln,
                format!("bone `{}` appears twice in frame {}", t[0], f.number),
            ));
        }
        f.seen[j] = true;
        if t.len() - 1 != expected(j) {
            return Err(parse_err(
                path,
                ln,
                format!(
                    "bone `{}` has {} dof(s) but {} value(s)",
                    t[0],
                    expected(j),
                    t.len() - 1
                ),
            ));
        }
        vals.clear();
        for tok in &t[1..] {
            vals.push(number(path, ln, tok, t[0])?);
        }
        if j == 0 {
            let mut axes = Vec::with_capacity(3);
            let mut angles = Vec::with_capacity(3);
            for (c, v) in asf.root.channels.iter().zip(&vals) {
                match c {
                    Channel::Translate(a) => f.root_pos[axis_index(*a)] += v,
                    Channel::Rotate(a) => {
                        axes.push(*a);
                        angles.push(v * angle_scale);
                    }
                }
            }
            let m = fixed_axes_rotation(&axes, &angles);
            f.local[0] = asf.root_c * m * asf.root_c.transpose();
        } else {
            let b = &asf.bones[j - 1];
            let angles: Vec<f64> = vals.iter().map(|v| v * angle_scale).collect();
            let m = fixed_axes_rotation(&b.dofs, &angles);
            let c = asf.bone_c[j - 1];
            f.local[j] = c * m * c.transpose();
        }
    }
    match frame {
        Some(f) => finish(f, &mut root_pos, &mut local)?,
        None => return Err(DataError::invalid(path, "no frames")),
    }
    Ok((root_pos, local))
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::{axis_rotation, geodesic_angle};

    const POS_TOL: f64 = 1e-9;
    const ROT_TOL_RAD: f64 = 1e-9;

    /// Two-segment arm: `upper` leaves the root along +X (length 2) and has its dof frame rotated
    /// 90° about Z; `lower` continues along +X (length 1) with no axis rotation.
    const ASF: &str = "# test skeleton\r
:version 1.10\r
:name TEST\r
:units\r
  mass 1.0\r
  length 0.45\r
  angle deg\r
:documentation\r
  free text: anything\r
:root\r
   order TX TY TZ RX RY RZ\r
   axis XYZ\r
   position 0 0 0\r
   orientation 0 0 0\r
:bonedata\r
  begin\r
     id 1\r
     name upper\r
     direction 1 0 0\r
     length 2\r
     axis 0 0 90  XYZ\r
    dof rx ry rz\r
    limits (-160.0 20.0)\r
           (-70.0 70.0)\r
           (-60.0 70.0)\r
  end\r
  begin\r
     id 2\r
     name lower\r
     direction 1 0 0\r
     length 1\r
     axis 0 0 0  XYZ\r
    dof rx rz\r
  end\r
  begin\r
     id 3\r
     name side\r
     direction 0 1 0\r
     length 0.5\r
     axis 0 0 0  XYZ\r
  end\r
:hierarchy\r
  begin\r
    root upper side\r
    upper lower\r
  end\r
";

    fn motion(amc: &str) -> Result<SourceMotion> {
        parse_asf_amc(Path::new("t.asf"), ASF, Path::new("t.amc"), amc)
    }

    fn parse_line(r: Result<SourceMotion>) -> (usize, String) {
        match r {
            Err(DataError::Parse { line, msg, .. }) => (line, msg),
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    #[test]
    fn skeleton_layout_and_rest_pose() {
        let m = motion(":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0 0\n")
            .unwrap();
        let s = &m.skeleton;
        assert_eq!(s.names, ["root", "upper", "lower", "side"]);
        assert_eq!(s.parents, [None, Some(0), Some(1), Some(0)]);
        assert_eq!(s.end_sites[0], None);
        assert_eq!(s.end_sites[1], None);
        assert_eq!(s.end_sites[2], Some(Vec3::new(1.0, 0.0, 0.0)));
        assert_eq!(s.end_sites[3], Some(Vec3::new(0.0, 0.5, 0.0)));
        assert_eq!(
            (m.fps, m.format, m.up),
            (CMU_FPS, "asf/amc", Some(UpAxis::Y))
        );
        // Zero dofs: every local rotation is the identity, joints sit at bone starts.
        assert!(
            m.local[0]
                .iter()
                .all(|r| (r - Mat3::identity()).norm() < ROT_TOL_RAD)
        );
        let p = m.positions(0);
        let want = [
            Vec3::zeros(),
            Vec3::zeros(),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::zeros(),
        ];
        for (a, b) in p.iter().zip(&want) {
            assert!((a - b).norm() < POS_TOL, "{a} vs {b}");
        }
    }

    /// `upper`'s dof frame is rotated 90° about Z, so its local `rx` turns about world +Y:
    /// rx = 90° takes the +X bone to −Z. Root translation moves everything.
    #[test]
    fn dof_frame_rotation_is_analytic() {
        let m = motion("1\nroot 1 2 3 0 0 0\nupper 90 0 0\nlower 0 0\n").unwrap();
        let p = m.positions(0);
        assert!((p[0] - Vec3::new(1.0, 2.0, 3.0)).norm() < POS_TOL);
        // lower starts at upper's end: root + 2 · (−Z).
        assert!(
            (p[2] - Vec3::new(1.0, 2.0, 1.0)).norm() < POS_TOL,
            "{}",
            p[2]
        );
        let g = m.global(0);
        let want = axis_rotation(Axis::Y, std::f64::consts::FRAC_PI_2);
        assert!(geodesic_angle(&g[1], &want) < ROT_TOL_RAD);
    }

    /// Dofs `rx ry rz` compose as `Rz · Ry · Rx` (fixed axes, x first); a missing dof is zero.
    #[test]
    fn euler_order_is_static_xyz() {
        let cases: [(&str, [f64; 3], [f64; 2]); 3] = [
            ("10 20 30", [10.0, 20.0, 30.0], [0.0, 0.0]),
            ("-45 5 60", [-45.0, 5.0, 60.0], [15.0, -25.0]),
            ("0 90 0", [0.0, 90.0, 0.0], [-30.0, 40.0]),
        ];
        for (root_rot, [a, b, c], [lx, lz]) in cases {
            let amc = format!("7\nroot 0 0 0 {root_rot}\nupper 0 0 0\nlower {lx} {lz}\n");
            let m = motion(&amc).unwrap();
            let r = |ax, d: f64| axis_rotation(ax, d.to_radians());
            let want_root = r(Axis::Z, c) * r(Axis::Y, b) * r(Axis::X, a);
            assert!(
                geodesic_angle(&m.local[0][0], &want_root) < ROT_TOL_RAD,
                "{root_rot}"
            );
            let want_lower = r(Axis::Z, lz) * r(Axis::X, lx);
            assert!(geodesic_angle(&m.local[0][2], &want_lower) < ROT_TOL_RAD);
        }
    }

    #[test]
    fn radians_header_and_bones_in_any_order() {
        let m = motion(":RADIANS\n1\nlower 0 0\nupper 0 0 0\nroot 0 0 0 0 0 1.5707963267948966\n2\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0 0\n")
            .unwrap();
        assert_eq!(m.frames(), 2);
        let want = axis_rotation(Axis::Z, std::f64::consts::FRAC_PI_2);
        assert!(geodesic_angle(&m.local[0][0], &want) < ROT_TOL_RAD);
    }

    /// `angle rad` in the ASF applies to its `axis` values and to the AMC values.
    #[test]
    fn radian_skeleton() {
        let asf = ASF
            .replace("angle deg", "angle rad")
            .replace("axis 0 0 90  XYZ", "axis 0 0 1.5707963267948966  XYZ");
        let m = parse_asf_amc(
            Path::new("t.asf"),
            &asf,
            Path::new("t.amc"),
            "1\nroot 0 0 0 0 0 0\nupper 1.5707963267948966 0 0\nlower 0 0\n",
        )
        .unwrap();
        let want = axis_rotation(Axis::Y, std::f64::consts::FRAC_PI_2);
        assert!(geodesic_angle(&m.global(0)[1], &want) < ROT_TOL_RAD);
    }

    #[test]
    fn amc_errors_name_the_line() {
        let cases: [(&str, usize, &str); 9] = [
            (
                "1\nroot 0 0 0 0 0 0\nupper 0 x 0\nlower 0 0\n",
                3,
                "not a finite number",
            ),
            (
                "1\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0 0\nelbow 1\n",
                5,
                "not in the skeleton",
            ),
            (
                "1\nroot 0 0 0 0 0 0\nupper 0 0\nlower 0 0\n",
                3,
                "3 dof(s) but 2",
            ),
            (
                "1\nroot 0 0 0 0 0\nupper 0 0 0\nlower 0 0\n",
                2,
                "6 dof(s) but 5",
            ),
            (
                "1\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0 0\n2\nroot 0 0 0 0 0 0\nupper 0 0 0\n",
                5,
                "truncated: no values for lower",
            ),
            (
                "1\nroot 0 0 0 0 0 0\nlower 0 0\n2\n",
                1,
                "truncated: no values for upper",
            ),
            (
                "1\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0 0\n3\n",
                5,
                "follows 1",
            ),
            ("upper 0 0 0\n", 1, "before the first frame"),
            ("1\nroot 0 0 0 0 0 0\nroot 0 0 0 0 0 0\n", 3, "twice"),
        ];
        for (amc, line, msg) in cases {
            let (l, m) = parse_line(motion(amc));
            assert_eq!(l, line, "{amc:?}: {m}");
            assert!(m.contains(msg), "{amc:?}: `{m}` lacks `{msg}`");
        }
        assert!(matches!(
            motion("# nothing\n"),
            Err(DataError::Invalid { .. })
        ));
    }

    #[test]
    fn asf_errors_name_the_line() {
        let amc = "1\nroot 0 0 0 0 0 0\n";
        let cases: [(&str, &str, usize, &str); 6] = [
            ("length 2\r", "length two\r", 20, "not a finite number"),
            ("dof rx rz\r", "dof rx tz\r", 33, "not supported"),
            (
                "axis 0 0 0  XYZ\r\n    dof rx rz",
                "axis 0 0 0  XYW\r\n    dof rx rz",
                32,
                "rotation order",
            ),
            (
                "upper lower\r",
                "upper lower elbow\r",
                45,
                "unknown bone `elbow`",
            ),
            (
                "root upper side\r",
                "root upper side lower\r",
                45,
                "second parent",
            ),
            ("     name side\r", "     name upper\r", 37, "used twice"),
        ];
        for (from, to, line, msg) in cases {
            assert!(ASF.contains(from), "{from:?}");
            let asf = ASF.replacen(from, to, 1);
            let r = parse_asf_amc(Path::new("t.asf"), &asf, Path::new("t.amc"), amc);
            let (l, m) = parse_line(r);
            assert_eq!(l, line, "{to:?}: {m}");
            assert!(m.contains(msg), "{to:?}: `{m}` lacks `{msg}`");
        }
        let unlinked = ASF.replace("root upper side\r", "root upper\r");
        let r = parse_asf_amc(Path::new("t.asf"), &unlinked, Path::new("t.amc"), amc);
        assert!(
            matches!(&r, Err(DataError::Invalid { msg, .. }) if msg.contains("side")),
            "{r:?}"
        );
    }

    #[test]
    fn finds_the_subject_skeleton() {
        let dir = tempfile::tempdir().unwrap();
        let touch = |n: &str| std::fs::write(dir.path().join(n), "").unwrap();
        touch("07_03.amc");
        touch("09.asf");
        // The only .asf in the folder.
        assert_eq!(
            find_asf_for_amc(&dir.path().join("07_03.amc")),
            Some(dir.path().join("09.asf"))
        );
        touch("07.asf");
        assert_eq!(
            find_asf_for_amc(&dir.path().join("07_03.amc")),
            Some(dir.path().join("07.asf"))
        );
        // Two candidates and no subject match.
        assert_eq!(find_asf_for_amc(&dir.path().join("08_01.amc")), None);
        let empty = tempfile::tempdir().unwrap();
        assert_eq!(find_asf_for_amc(&empty.path().join("01_01.amc")), None);
        // Through `.gz`, either side compressed.
        let gz = tempfile::tempdir().unwrap();
        let touch = |n: &str| std::fs::write(gz.path().join(n), "").unwrap();
        touch("02_01.amc.gz");
        touch("02.asf.gz");
        touch("03.ASF");
        touch("03_01.amc");
        for (amc, asf) in [
            ("02_01.amc.gz", "02.asf.gz"),
            ("03_01.amc", "03.ASF"),
            ("03_02.amc.gz", "03.ASF"),
        ] {
            assert_eq!(
                find_asf_for_amc(&gz.path().join(amc)),
                Some(gz.path().join(asf)),
                "{amc}"
            );
        }
    }

    fn cmu(name: &str) -> Option<PathBuf> {
        Some(
            crate::test_data::shared_data()?
                .join("mocap/cmu/asf_amc")
                .join(name),
        )
    }

    /// Frame counts as stated by the data's SOURCES.md (01_01: 2751, 11_01: 597), the 31 CMU
    /// joints, and the CMU rest skeleton standing upright (head above the feet along +Y).
    #[test]
    fn reads_cmu_takes() {
        for (amc, frames) in [("01_01.amc", 2751), ("11_01.amc", 597)] {
            let Some(amc) = cmu(amc) else { return };
            let asf = find_asf_for_amc(&amc).expect("subject skeleton");
            let m = read_asf_amc(&asf, &amc).unwrap();
            assert_eq!(m.frames(), frames);
            assert_eq!(m.skeleton.len(), 31);
            let rest = m.skeleton.rest_positions();
            let y = |n: &str| rest[m.skeleton.index(n).unwrap()].y;
            assert!(
                y("head") > y("thorax") && y("thorax") > y("lfemur") && y("lfemur") > y("lfoot")
            );
            assert!(
                rest[m.skeleton.index("lfemur").unwrap()].x > 0.0,
                "subject's left is +X"
            );
            for t in [0, frames / 2, frames - 1] {
                assert!(
                    m.global(t)
                        .iter()
                        .all(|r| aagc_body::rotation::is_rotation(r, 1e-9))
                );
            }
        }
    }
}
