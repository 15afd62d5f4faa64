//! Skeleton rendering for AAGC-LSTM: animated GIFs ([`write_gif`]) and PNG contact sheets
//! ([`write_contact_sheet`]) of SMPL poses, ground truth beside prediction.
//!
//! Pure drawing on an indexed-colour raster with a built-in 5×7 bitmap font; no ML
//! dependencies (only `aagc-body` for the skeleton tree and FK, `gif` and `png` to encode).
//!
//! # Input
//! A [`Clip`] holds one or more [`Track`]s of the same length. A track is a sequence of SMPL
//! joint positions, `[T][24][3]`, **metres, SMPL body axes (+Y up, +Z the subject's front, +X
//! the subject's left), root-relative** (the pelvis at or near the origin), as
//! [`positions_from_nodes`] computes them from the network's 15 node rotations — the same FK the
//! metrics use (`aagc_body::metrics`).
//!
//! # Layout (one image per frame)
//! - A header: the clip title; `frame N/T  t.tt s`; and, when the clip has per-frame errors,
//!   `Ang 12.3°  Pos 4.5 cm` for the current frame.
//! - One column per track (e.g. ground truth | prediction), one row per [`View`] (default
//!   front, then side), each panel `panel_px × panel_px`, labelled `<track> · <view>`.
//! - A thin error strip along the bottom (when the clip has errors): Ang Err and Pos Err over
//!   the whole clip, each scaled to its own maximum (printed in the strip's label), with a
//!   cursor at the current frame.
//!
//! # Decisions
//! - **Views.** Orthographic. *Front*: seen from in front of the subject (camera on +Z looking
//!   at −Z), image right = +X = the subject's **left** (as when facing a person), image up =
//!   +Y. *Side*: seen from the subject's right (camera on −X), image right = +Z = the subject's
//!   front, image up = +Y.
//! - **One scale per clip**: the bounding box of every joint of every frame of every track
//!   (extents clamped to at least [`MIN_EXTENT_M`]) fits the panel's drawing area; both views
//!   and all tracks use the same metres-per-pixel, so lengths compare across panels. Each view
//!   is centred on the box.
//! - **Floor line** at the lowest joint height of the whole clip (the positions are
//!   root-relative, so this is "the lowest the feet get", not a measured floor).
//! - **Colours**: a track's bones are drawn in three shades of its colour: torso (spine, neck,
//!   head) the colour itself, **left limbs lighter** (mixed 45 % towards white), **right limbs
//!   darker** (×0.65), so a left/right swap shows; joints are dots in a dark shade (×0.4).
//!   Defaults: ground truth grey-green [`GROUND_TRUTH_COLOR`], prediction orange
//!   [`PREDICTION_COLOR`]. Plain (not anti-aliased) 2-px lines, so every image uses one small
//!   fixed palette (≤ 64 colours).
//! - **Frames of a GIF**: source frames `0, stride, 2·stride, …`, at most `max_frames` of them;
//!   delays in whole centiseconds that add up to real time (frame k gets
//!   `round(100 (k + 1) s / fps) − round(100 k s / fps)`, s = stride: 3, 4, 3, 3, 4, 3, … cs for
//!   60 Hz at stride 2), but at least 2 cs (browsers slow shorter delays to 10 cs), so stride 1
//!   at 60 Hz plays at 50 frames/s, slower than real time. Frames
//!   after the first store only the rectangle that changed, unchanged pixels in it
//!   transparent (disposal "keep"): this is what keeps a 300-frame GIF small. Loops forever.
//! - **Contact sheet**: `count` frames evenly spaced over the whole clip (first and last
//!   included, `round(i · (T − 1) / (count − 1))`), each a full rendered frame, in a grid of
//!   `ceil(sqrt(count))` columns; indexed-colour PNG.
//! - **Writes are atomic** ([`aagc_body::atomic::write_atomic`], the workspace's one atomic
//!   writer): a temporary file `.<name>.<pid>.tmp` in the target's folder, fsynced, then renamed
//!   over the target.

mod canvas;
mod clip;
mod encode;
mod error;
pub mod font;
mod render;

pub use canvas::Canvas;
pub use clip::*;
pub use error::{Result, VizError};

use aagc_body::skeleton::NUM_JOINTS;
use std::path::{Path, PathBuf};

/// The source frames a GIF of a `frames`-frame clip shows: `0, stride, …`, at most
/// `max_frames`.
pub fn gif_frame_indices(frames: usize, opts: &RenderOptions) -> Vec<usize> {
    (0..frames)
        .step_by(opts.stride.max(1))
        .take(opts.max_frames)
        .collect()
}

/// `count` frames evenly spaced over `frames` (first and last included; fewer when the clip
/// is shorter than `count`).
pub fn sheet_frame_indices(frames: usize, count: usize) -> Vec<usize> {
    let count = count.min(frames);
    match count {
        0 => Vec::new(),
        1 => vec![0],
        _ => {
            let mut v: Vec<usize> = (0..count)
                .map(|i| ((i * (frames - 1)) as f64 / (count - 1) as f64).round() as usize)
                .collect();
            v.dedup();
            v
        }
    }
}

/// GIF frame delays in centiseconds for `frames` frames of `stride` source frames at `fps`:
/// whole centiseconds that add up to real time, each at least 2 (see the crate doc).
pub fn gif_delays_cs(fps: f64, stride: usize, frames: usize) -> Vec<u16> {
    let at = |k: usize| (100.0 * (k * stride) as f64 / fps).round();
    (0..frames)
        .map(|k| (at(k + 1) - at(k)).clamp(2.0, 65535.0) as u16)
        .collect()
}

/// What [`write_gif`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct GifInfo {
    /// The file.
    pub path: PathBuf,
    /// Frames in the GIF.
    pub frames: usize,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// File size, bytes.
    pub bytes: u64,
    /// Shortest delay per frame, centiseconds ([`gif_delays_cs`]).
    pub delay_cs: u16,
    /// Playing time of one loop, seconds (the sum of the delays).
    pub duration_s: f64,
    /// The source frames shown, first and last.
    pub source_range: (usize, usize),
}

/// What [`write_contact_sheet`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SheetInfo {
    /// The file.
    pub path: PathBuf,
    /// The source frames shown, in order (row-major in the grid).
    pub frames: Vec<usize>,
    /// Grid columns and rows.
    pub grid: (u32, u32),
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// File size, bytes.
    pub bytes: u64,
}

/// Renders source frame `frame` of `clip` as an RGB image (what one GIF frame shows).
pub fn render_frame(clip: &Clip, opts: &RenderOptions, frame: usize) -> Result<RgbImage> {
    let r = render::Renderer::new(clip, opts)?;
    if frame >= clip.frames() {
        return Err(VizError::Invalid {
            field: "frame".into(),
            msg: format!("{frame} is past the clip's {} frames", clip.frames()),
        });
    }
    let c = r.frame(frame);
    Ok(render::to_rgb(&c, r.palette()))
}

/// Where the renderer draws joint `joint` of source frame `frame` of track `track` in view
/// row `view_row` of a rendered frame: image coordinates `[x, y]`, pixels (y down).
pub fn joint_pixel(
    clip: &Clip,
    opts: &RenderOptions,
    track: usize,
    view_row: usize,
    frame: usize,
    joint: usize,
) -> Result<[f64; 2]> {
    let r = render::Renderer::new(clip, opts)?;
    let bad = |field: &str, v: usize, n: usize| VizError::Invalid {
        field: field.into(),
        msg: format!("{v} is not below {n}"),
    };
    let t = clip
        .tracks
        .get(track)
        .ok_or_else(|| bad("track", track, clip.tracks.len()))?;
    let p = t
        .frames
        .get(frame)
        .ok_or_else(|| bad("frame", frame, clip.frames()))?;
    let view = *opts
        .views
        .get(view_row)
        .ok_or_else(|| bad("view_row", view_row, opts.views.len()))?;
    let j = p
        .get(joint)
        .ok_or_else(|| bad("joint", joint, NUM_JOINTS))?;
    Ok(r.project(track, view_row, view, j))
}

/// Writes `clip` as an animated GIF (see the crate doc for frames, delay and layout).
pub fn write_gif(path: &Path, clip: &Clip, opts: &RenderOptions) -> Result<GifInfo> {
    let r = render::Renderer::new(clip, opts)?;
    let idx = gif_frame_indices(clip.frames(), opts);
    let delays = gif_delays_cs(clip.fps, opts.stride, idx.len());
    let bytes = encode::gif_bytes(&r, &idx, &delays).map_err(|msg| VizError::Encode {
        path: path.to_path_buf(),
        msg,
    })?;
    aagc_body::atomic::write_atomic(path, &bytes)?;
    Ok(GifInfo {
        path: path.to_path_buf(),
        frames: idx.len(),
        width: r.width(),
        height: r.height(),
        bytes: bytes.len() as u64,
        delay_cs: delays.iter().copied().min().unwrap_or(2),
        duration_s: delays.iter().map(|&d| f64::from(d)).sum::<f64>() / 100.0,
        source_range: (idx[0], *idx.last().expect("at least one frame")),
    })
}

/// Writes a PNG grid of `count` evenly spaced frames of `clip` ([`sheet_frame_indices`]).
pub fn write_contact_sheet(
    path: &Path,
    clip: &Clip,
    opts: &RenderOptions,
    count: usize,
) -> Result<SheetInfo> {
    if count == 0 {
        return Err(VizError::Invalid {
            field: "count".into(),
            msg: "a contact sheet needs at least one frame".into(),
        });
    }
    let r = render::Renderer::new(clip, opts)?;
    let frames = sheet_frame_indices(clip.frames(), count);
    let (sheet, grid) = render::sheet(&r, &frames);
    let bytes = encode::png_bytes(&sheet, r.palette()).map_err(|msg| VizError::Encode {
        path: path.to_path_buf(),
        msg,
    })?;
    aagc_body::atomic::write_atomic(path, &bytes)?;
    Ok(SheetInfo {
        path: path.to_path_buf(),
        frames,
        grid,
        width: sheet.width,
        height: sheet.height,
        bytes: bytes.len() as u64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::Body;
    use aagc_body::Mat3;
    use aagc_body::graph::NUM_NODES;
    use aagc_body::rotation::axis_angle_to_matrix;
    use aagc_body::skeleton::Skeleton;
    use aagc_body::skeleton::joint_index;
    use render::{Shade, shade_color};

    const POS_TOL_M: f64 = 1e-12;
    /// A projected joint lies within this many pixels of where it is expected (rounding).
    const PIXEL_TOL: f64 = 1e-9;

    fn j(name: &str) -> usize {
        joint_index(name).unwrap()
    }

    /// `frames` frames: the rest pose with the left arm (shoulder and elbow) raised by an angle
    /// that grows with the frame, and a knee bend on the right.
    fn moving_nodes(frames: usize) -> Vec<[Mat3; NUM_NODES]> {
        (0..frames)
            .map(|t| {
                let a = 1.2 * (t as f64 * 0.05).sin();
                let mut n = [Mat3::identity(); NUM_NODES];
                let arm = axis_angle_to_matrix(aagc_body::Vec3::new(0.0, 0.0, a));
                n[11] = arm; // L_Shoulder
                n[13] = arm; // L_Elbow
                let knee = axis_angle_to_matrix(aagc_body::Vec3::new(0.8 * a.abs(), 0.0, 0.0));
                n[4] = knee; // R_Knee
                n
            })
            .collect()
    }

    fn clip(frames: usize, tracks: usize, errors: bool) -> Clip {
        let sk = Skeleton::smpl(Body::Neutral);
        let pos = positions_from_nodes(&moving_nodes(frames), &sk);
        let colours = [GROUND_TRUTH_COLOR, PREDICTION_COLOR, [40, 90, 200]];
        Clip {
            title: "test clip".into(),
            fps: 60.0,
            tracks: (0..tracks)
                .map(|i| Track {
                    label: ["ground truth", "prediction", "third"][i].into(),
                    color: colours[i],
                    frames: pos.clone(),
                })
                .collect(),
            frame_errors_deg: errors.then(|| (0..frames).map(|t| t as f64 * 0.1).collect()),
            frame_errors_cm: errors.then(|| (0..frames).map(|t| 5.0 + (t % 7) as f64).collect()),
        }
    }

    #[test]
    fn positions_from_identity_nodes_are_the_rest_pose_relative_to_the_pelvis() {
        let sk = Skeleton::smpl(Body::Neutral);
        let p = positions_from_nodes(&[[Mat3::identity(); NUM_NODES]], &sk);
        for k in 0..NUM_JOINTS {
            let want = sk.rest_joints[k] - sk.rest_joints[0];
            for a in 0..3 {
                assert!(
                    (p[0][k][a] - want[a]).abs() < POS_TOL_M,
                    "joint {k} axis {a}"
                );
            }
        }
        // +Y up: the head is above the pelvis, the ankles below; +X is the subject's left.
        assert!(p[0][j("Head")][1] > 0.4 && p[0][j("L_Ankle")][1] < -0.7);
        assert!(p[0][j("L_Hand")][0] > 0.5 && p[0][j("R_Hand")][0] < -0.5);
    }

    #[test]
    fn from_nodes_matches_the_metrics_and_truncates() {
        const ERR_TOL: f64 = 1e-9;
        let sk = Skeleton::smpl(Body::Neutral);
        let truth = moving_nodes(30);
        let mut pred = truth.clone();
        // A 10° error on one node of 15 (R_Hip): Ang Err 10/15° on every frame.
        let tilt = axis_angle_to_matrix(aagc_body::Vec3::new(10f64.to_radians(), 0.0, 0.0));
        for n in &mut pred {
            n[1] = tilt * n[1];
        }
        let c = Clip::from_nodes("x", 60.0, Some(&truth), &pred, &sk).unwrap();
        assert_eq!(c.tracks.len(), 2);
        assert_eq!(c.tracks[0].color, GROUND_TRUTH_COLOR);
        for &e in c.frame_errors_deg.as_ref().unwrap() {
            assert!((e - 10.0 / 15.0).abs() < ERR_TOL, "{e}");
        }
        // The hip's children move: Pos Err > 0; the truth track is the FK of the truth.
        assert!(c.frame_errors_cm.as_ref().unwrap().iter().all(|&e| e > 0.1));
        assert_eq!(c.tracks[0].frames, positions_from_nodes(&truth, &sk));
        let c = c.truncated(7);
        assert_eq!(c.frames(), 7);
        assert_eq!(c.frame_errors_cm.as_ref().unwrap().len(), 7);
        c.validate().unwrap();
        let alone = Clip::from_nodes("x", 60.0, None, &pred, &sk).unwrap();
        assert_eq!(alone.tracks.len(), 1);
        assert!(alone.frame_errors_deg.is_none());
        let e = Clip::from_nodes("x", 60.0, Some(&truth[..3]), &pred, &sk).unwrap_err();
        assert!(e.to_string().contains("has 30 frames"), "{e}");
        assert!(matches!(
            Clip::from_nodes("x", 60.0, None, &[], &sk),
            Err(VizError::NoFrames { .. })
        ));
    }

    #[test]
    fn views_are_upright_unmirrored_and_share_one_scale() {
        let c = clip(3, 2, true);
        let o = RenderOptions::default();
        let px = |track, row, name: &str| joint_pixel(&c, &o, track, row, 0, j(name)).unwrap();
        for track in 0..2 {
            for row in 0..2 {
                // Image y grows downwards: head above pelvis above ankle.
                assert!(px(track, row, "Head")[1] < px(track, row, "Pelvis")[1]);
                assert!(px(track, row, "Pelvis")[1] < px(track, row, "L_Ankle")[1]);
            }
            // Front view: the subject's left hand on the image's right.
            assert!(px(track, 0, "L_Hand")[0] > px(track, 0, "R_Hand")[0]);
            // Side view: the toes (+Z, in front of the ankle) to the right of the ankle.
            assert!(px(track, 1, "L_Foot")[0] > px(track, 1, "L_Ankle")[0]);
        }
        // Same metres per pixel everywhere: the pelvis–head distance in image y, per panel.
        let sk = Skeleton::smpl(Body::Neutral);
        let dy_m = sk.rest_joints[j("Head")].y - sk.rest_joints[0].y;
        let s = |t, r| (px(t, r, "Pelvis")[1] - px(t, r, "Head")[1]) / dy_m;
        for (t, r) in [(0, 1), (1, 0), (1, 1)] {
            assert!((s(t, r) - s(0, 0)).abs() < PIXEL_TOL, "panel ({t}, {r})");
        }
        // Column 1 is column 0 shifted by one panel width.
        let (a, b) = (px(0, 0, "Head"), px(1, 0, "Head"));
        assert!((b[0] - a[0] - f64::from(o.panel_px)).abs() < PIXEL_TOL);
        assert!((b[1] - a[1]).abs() < PIXEL_TOL);
    }

    #[test]
    fn every_joint_lands_inside_its_panel_for_every_frame() {
        let c = clip(120, 2, true);
        let o = RenderOptions::default();
        let r = render::Renderer::new(&c, &o).unwrap();
        let p = i64::from(o.panel_px);
        for t in 0..c.frames() {
            for (col, track) in c.tracks.iter().enumerate() {
                for (row, view) in o.views.iter().enumerate() {
                    let (ox, oy) = r.panel_origin(col, row);
                    for (k, q) in track.frames[t].iter().enumerate() {
                        let [x, y] = r.project(col, row, *view, q);
                        let inside = x > ox as f64 && x < (ox + p) as f64;
                        let inside = inside && y > oy as f64 && y < (oy + p) as f64;
                        assert!(
                            inside,
                            "frame {t} col {col} row {row} joint {k}: ({x}, {y})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn joints_bones_and_left_right_shades_land_on_their_pixels() {
        let c = clip(3, 2, true);
        let o = RenderOptions::default();
        let img = render_frame(&c, &o, 2).unwrap();
        let at = |p: [f64; 2]| img.pixel(p[0] as u32, p[1] as u32).unwrap();
        for (track, base) in [(0, GROUND_TRUTH_COLOR), (1, PREDICTION_COLOR)] {
            for name in ["Head", "L_Wrist", "R_Knee", "Pelvis"] {
                let p = joint_pixel(&c, &o, track, 0, 2, j(name)).unwrap();
                assert_eq!(
                    at(p),
                    shade_color(base, Shade::Joint),
                    "track {track} {name}"
                );
            }
            // Midpoints of the forearms (front view): left lighter, right darker.
            let mid = |a: &str, b: &str| {
                let (p, q) = (
                    joint_pixel(&c, &o, track, 0, 2, j(a)).unwrap(),
                    joint_pixel(&c, &o, track, 0, 2, j(b)).unwrap(),
                );
                [(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0]
            };
            assert_eq!(
                at(mid("L_Elbow", "L_Wrist")),
                shade_color(base, Shade::Left)
            );
            assert_eq!(
                at(mid("R_Elbow", "R_Wrist")),
                shade_color(base, Shade::Right)
            );
            assert_eq!(at(mid("Spine3", "Neck")), shade_color(base, Shade::Torso));
        }
        // The shades differ from each other.
        let s: Vec<_> = [Shade::Torso, Shade::Left, Shade::Right, Shade::Joint]
            .iter()
            .map(|&s| shade_color(PREDICTION_COLOR, s))
            .collect();
        for a in 0..4 {
            for b in a + 1..4 {
                assert_ne!(s[a], s[b]);
            }
        }
    }

    #[test]
    fn header_text_keeps_its_size_from_frame_to_frame() {
        // One 240-px column: "frame 0/200  0.00 s" fits at scale 2, "frame 199/200  3.32 s"
        // does not; both frames must use the same scale (the glyph height of line 1).
        let mut c = clip(200, 1, true);
        c.frame_errors_deg = Some((0..200).map(|t| t as f64).collect());
        let o = RenderOptions::default();
        let text = shade_color([28, 28, 30], Shade::Torso);
        let rows_with_text = |t: usize| {
            let img = render_frame(&c, &o, t).unwrap();
            let r = render::Renderer::new(&c, &o).unwrap();
            let (_, top) = r.panel_origin(0, 0);
            (0..top as u32)
                .filter(|&y| (0..img.width).any(|x| img.pixel(x, y) == Some(text)))
                .count()
        };
        assert_eq!(rows_with_text(0), rows_with_text(199));
    }

    #[test]
    fn frame_indices_delay_and_sheet_spacing() {
        let o = RenderOptions {
            stride: 3,
            max_frames: 4,
            ..RenderOptions::default()
        };
        assert_eq!(gif_frame_indices(10, &o), vec![0, 3, 6, 9]);
        assert_eq!(gif_frame_indices(100, &o), vec![0, 3, 6, 9]);
        assert_eq!(gif_frame_indices(2, &o), vec![0]);
        assert_eq!(sheet_frame_indices(101, 5), vec![0, 25, 50, 75, 100]);
        assert_eq!(sheet_frame_indices(3, 8), vec![0, 1, 2]);
        assert_eq!(sheet_frame_indices(7, 1), vec![0]);
        let cases: [(f64, usize, usize, &[u16]); 5] = [
            (60.0, 1, 4, &[2, 2, 2, 2]),
            (60.0, 2, 6, &[3, 4, 3, 3, 4, 3]),
            (60.0, 3, 3, &[5, 5, 5]),
            (30.0, 1, 3, &[3, 4, 3]),
            (10.0, 1, 2, &[10, 10]),
        ];
        for (fps, stride, n, want) in cases {
            assert_eq!(
                gif_delays_cs(fps, stride, n),
                want,
                "{fps} Hz stride {stride}"
            );
        }
        // Real time over a whole loop: 300 frames of stride 2 at 60 Hz are 10 s.
        let total: u32 = gif_delays_cs(60.0, 2, 300)
            .iter()
            .map(|&d| u32::from(d))
            .sum();
        assert_eq!(total, 1000);
    }

    /// Decodes a GIF into fully composited RGB frames (disposal "keep", transparency).
    fn decode_gif(path: &Path) -> (u16, u16, Vec<Vec<u8>>, Vec<u16>, gif::Repeat) {
        let mut opts = gif::DecodeOptions::new();
        opts.set_color_output(gif::ColorOutput::Indexed);
        let mut d = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
        let (w, h) = (d.width(), d.height());
        let pal = d.global_palette().unwrap().to_vec();
        let mut screen = vec![0u8; w as usize * h as usize * 3];
        let (mut frames, mut delays) = (Vec::new(), Vec::new());
        while let Some(f) = d.read_next_frame().unwrap() {
            for y in 0..f.height as usize {
                for x in 0..f.width as usize {
                    let i = f.buffer[y * f.width as usize + x];
                    if Some(i) == f.transparent {
                        continue;
                    }
                    let o = 3 * ((y + f.top as usize) * w as usize + x + f.left as usize);
                    screen[o..o + 3].copy_from_slice(&pal[3 * i as usize..3 * i as usize + 3]);
                }
            }
            frames.push(screen.clone());
            delays.push(f.delay);
        }
        (w, h, frames, delays, d.repeat())
    }

    #[test]
    fn a_two_frame_gif_round_trips_through_the_decoder() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("two.gif");
        let c = clip(2, 2, true);
        let o = RenderOptions {
            stride: 1,
            ..RenderOptions::default()
        };
        let info = write_gif(&path, &c, &o).unwrap();
        assert_eq!(info.frames, 2);
        assert_eq!(info.bytes, std::fs::metadata(&path).unwrap().len());
        let (w, h, frames, delays, repeat) = decode_gif(&path);
        assert_eq!((u32::from(w), u32::from(h)), (info.width, info.height));
        assert_eq!(info.width, 2 * o.panel_px);
        assert_eq!(frames.len(), 2);
        assert_eq!(delays, vec![2, 2]);
        assert_eq!((info.delay_cs, info.duration_s), (2, 0.04));
        assert_eq!(repeat, gif::Repeat::Infinite);
        for t in 0..2 {
            // The composited GIF frame equals the directly rendered frame, pixel for pixel.
            let want = render_frame(&c, &o, t).unwrap();
            assert!(
                frames[t] == want.data,
                "frame {t} differs from render_frame"
            );
            let p = joint_pixel(&c, &o, 1, 0, t, j("L_Wrist")).unwrap();
            let i = 3 * (p[1] as usize * w as usize + p[0] as usize);
            assert_eq!(
                frames[t][i..i + 3],
                shade_color(PREDICTION_COLOR, Shade::Joint)
            );
        }
        // The left wrist moves between the frames (the arm is raised).
        let p0 = joint_pixel(&c, &o, 1, 0, 0, j("L_Wrist")).unwrap();
        let p1 = joint_pixel(&c, &o, 1, 0, 1, j("L_Wrist")).unwrap();
        assert!((p0[1] - p1[1]).abs() > 0.5, "{p0:?} {p1:?}");
    }

    #[test]
    fn contact_sheet_decodes_with_the_png_crate() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sheet.png");
        let c = clip(50, 1, false);
        let o = RenderOptions {
            panel_px: 160,
            ..RenderOptions::default()
        };
        let info = write_contact_sheet(&path, &c, &o, 5).unwrap();
        assert_eq!(info.frames, vec![0, 12, 25, 37, 49]);
        assert_eq!(info.grid, (3, 2));
        let frame = render_frame(&c, &o, 0).unwrap();
        assert_eq!(info.width, 3 * frame.width + 2 * 4);
        assert_eq!(info.height, 2 * frame.height + 4);
        let file = std::io::BufReader::new(std::fs::File::open(&path).unwrap());
        let mut dec = png::Decoder::new(file);
        dec.set_transformations(png::Transformations::EXPAND);
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let out = reader.next_frame(&mut buf).unwrap();
        assert_eq!((out.width, out.height), (info.width, info.height));
        assert_eq!(out.color_type, png::ColorType::Rgb);
        // Cell 4 (row 1, column 1) shows frame 37: its head joint has the joint colour.
        let p = joint_pixel(&c, &o, 0, 0, 37, j("Head")).unwrap();
        let (x, y) = (
            p[0] as usize + frame.width as usize + 4,
            p[1] as usize + frame.height as usize + 4,
        );
        let i = 3 * (y * out.width as usize + x);
        assert_eq!(buf[i..i + 3], shade_color(GROUND_TRUTH_COLOR, Shade::Joint));
        // And cell 0 equals the directly rendered frame 0 (first row of pixels).
        assert_eq!(
            buf[..3 * frame.width as usize],
            frame.data[..3 * frame.width as usize]
        );
    }

    #[test]
    fn bad_input_gives_errors_naming_what_is_wrong() {
        let o = RenderOptions::default();
        let good = clip(4, 2, true);
        type Edit = fn(&mut Clip, &mut RenderOptions);
        let cases: [(&str, Edit, &str); 11] = [
            ("no tracks", |c, _| c.tracks.clear(), "no tracks"),
            (
                "zero frames",
                |c, _| {
                    for t in &mut c.tracks {
                        t.frames.clear()
                    }
                },
                "track 0 (`ground truth`) has zero frames",
            ),
            (
                "lengths differ",
                |c, _| {
                    c.tracks[1].frames.pop();
                },
                "track 1 (`prediction`) has 3 frames, track 0 (`ground truth`) has 4",
            ),
            (
                "NaN position",
                |c, _| c.tracks[1].frames[2][18][1] = f64::NAN,
                "track 1 (`prediction`), frame 2, joint 18 (L_Elbow): position is not finite",
            ),
            (
                "infinite position",
                |c, _| c.tracks[0].frames[0][0][0] = f64::INFINITY,
                "frame 0, joint 0 (Pelvis)",
            ),
            ("fps", |c, _| c.fps = 0.0, "`fps`"),
            (
                "error length",
                |c, _| {
                    c.frame_errors_cm.as_mut().unwrap().pop();
                },
                "`frame_errors_cm`: 3 values for 4 frames",
            ),
            (
                "NaN error",
                |c, _| c.frame_errors_deg.as_mut().unwrap()[1] = f64::NAN,
                "`frame_errors_deg`: frame 1: NaN is not finite",
            ),
            ("stride", |_, o| o.stride = 0, "`stride`"),
            (
                "panel",
                |_, o| o.panel_px = 10,
                "`panel_px`: 10 is outside 64..=2048",
            ),
            ("views", |_, o| o.views.clear(), "`views`"),
        ];
        let dir = tempfile::tempdir().unwrap();
        for (what, edit, want) in cases {
            let (mut c, mut opts) = (good.clone(), o.clone());
            edit(&mut c, &mut opts);
            let path = dir.path().join("bad.gif");
            let e = write_gif(&path, &c, &opts).unwrap_err().to_string();
            assert!(e.contains(want), "{what}: `{e}` lacks `{want}`");
            assert!(!path.exists(), "{what}: a file was written");
            let e = write_contact_sheet(&dir.path().join("bad.png"), &c, &opts, 3).unwrap_err();
            assert!(e.to_string().contains(want), "{what} (sheet): {e}");
        }
        let e = write_contact_sheet(&dir.path().join("x.png"), &good, &o, 0).unwrap_err();
        assert!(e.to_string().contains("`count`"), "{e}");
        let e = render_frame(&good, &o, 4).unwrap_err();
        assert!(
            e.to_string()
                .contains("`frame`: 4 is past the clip's 4 frames"),
            "{e}"
        );
        let mut many = good.clone();
        many.tracks = vec![good.tracks[0].clone(); MAX_TRACKS + 1];
        assert!(
            write_gif(&dir.path().join("m.gif"), &many, &o)
                .unwrap_err()
                .to_string()
                .contains("9 tracks")
        );
        let e = write_gif(&dir.path().join("no/dir/x.gif"), &good, &o).unwrap_err();
        assert!(e.to_string().contains("no/dir"), "{e}");
    }

    #[test]
    fn a_300_frame_two_track_gif_stays_under_3_mb() {
        const MAX_GIF_BYTES: u64 = 3_000_000;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("long.gif");
        let mut c = clip(600, 2, true);
        // The prediction differs from the truth, as a real one does.
        let sk = Skeleton::smpl(Body::Neutral);
        let mut nodes = moving_nodes(600);
        for (t, n) in nodes.iter_mut().enumerate() {
            n[12] = axis_angle_to_matrix(aagc_body::Vec3::new(
                0.3 * (t as f64 * 0.03).cos(),
                0.0,
                -0.5,
            ));
        }
        c.tracks[1].frames = positions_from_nodes(&nodes, &sk);
        let t0 = std::time::Instant::now();
        let info = write_gif(&path, &c, &RenderOptions::default()).unwrap();
        let secs = t0.elapsed().as_secs_f64();
        println!(
            "300-frame GIF: {}×{} px, {} bytes ({:.1} KB/frame), {secs:.2} s",
            info.width,
            info.height,
            info.bytes,
            info.bytes as f64 / 1e3 / info.frames as f64
        );
        assert_eq!(info.frames, 300);
        assert_eq!(info.source_range, (0, 598));
        assert!(info.bytes < MAX_GIF_BYTES, "{} bytes", info.bytes);
        let (.., frames, _, _) = decode_gif(&path);
        assert_eq!(frames.len(), 300);
    }
}
