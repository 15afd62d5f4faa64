//! Layout and drawing of one frame (see the crate doc for the layout and the decisions).

use crate::canvas::Canvas;
use crate::clip::{Clip, RenderOptions, RgbImage, View};
use crate::error::{Result, VizError};
use crate::font::{self, LINE_H};
use aagc_body::skeleton::{JOINT_NAMES, NUM_JOINTS, PARENTS};

/// Palette indices of the fixed colours.
pub(crate) mod ix {
    /// Background.
    pub const BACKGROUND: u8 = 0;
    /// Text.
    pub const TEXT: u8 = 1;
    /// Floor line.
    pub const FLOOR: u8 = 2;
    /// Panel border.
    pub const BORDER: u8 = 3;
    /// Error strip background.
    pub const STRIP: u8 = 4;
    /// Ang Err curve.
    pub const ANG: u8 = 5;
    /// Pos Err curve.
    pub const POS: u8 = 6;
    /// Muted text (panel labels).
    pub const MUTED: u8 = 7;
    /// GIF transparency key (never drawn).
    pub const TRANSPARENT: u8 = 8;
    /// First track colour; track `i` uses `TRACK0 + 4 i + shade`.
    pub const TRACK0: u8 = 16;
    /// Palette entries.
    pub const PALETTE_LEN: usize = 64;
}

/// Shades of a track colour: torso, left limbs, right limbs, joints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Shade {
    Torso = 0,
    Left = 1,
    Right = 2,
    Joint = 3,
}

/// The palette index of `shade` of track `track`.
pub(crate) fn track_index(track: usize, shade: Shade) -> u8 {
    ix::TRACK0 + 4 * track as u8 + shade as u8
}

/// The sRGB colour of `shade` of `base`.
pub(crate) fn shade_color(base: [u8; 3], shade: Shade) -> [u8; 3] {
    let f = |c: u8| -> u8 {
        let c = f64::from(c);
        let v = match shade {
            Shade::Torso => c,
            Shade::Left => c + 0.45 * (255.0 - c),
            Shade::Right => 0.65 * c,
            Shade::Joint => 0.4 * c,
        };
        v.round().clamp(0.0, 255.0) as u8
    };
    [f(base[0]), f(base[1]), f(base[2])]
}

/// Side of the body a bone (parent → `child`) belongs to.
fn bone_shade(child: usize) -> Shade {
    let name = JOINT_NAMES[child];
    if name.starts_with("L_") {
        Shade::Left
    } else if name.starts_with("R_") {
        Shade::Right
    } else {
        Shade::Torso
    }
}

/// Axis-aligned bounds of every joint of every frame of every track, metres.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    min: [f64; 3],
    max: [f64; 3],
}

impl Bounds {
    fn of(clip: &Clip) -> Bounds {
        let mut b = Bounds {
            min: [f64::INFINITY; 3],
            max: [f64::NEG_INFINITY; 3],
        };
        for t in &clip.tracks {
            for f in &t.frames {
                for p in f {
                    for a in 0..3 {
                        b.min[a] = b.min[a].min(p[a]);
                        b.max[a] = b.max[a].max(p[a]);
                    }
                }
            }
        }
        b
    }

    fn extent(&self, a: usize) -> f64 {
        (self.max[a] - self.min[a]).max(crate::clip::MIN_EXTENT_M)
    }

    fn mid(&self, a: usize) -> f64 {
        0.5 * (self.max[a] + self.min[a])
    }
}

/// A prepared renderer: layout, palette and the static background of every frame.
pub(crate) struct Renderer<'a> {
    clip: &'a Clip,
    opts: &'a RenderOptions,
    palette: Vec<u8>,
    bounds: Bounds,
    /// Pixels per metre, shared by every panel.
    scale: f64,
    /// Header font scale.
    fs: u32,
    pad: i64,
    header_h: i64,
    label_h: i64,
    strip_h: i64,
    width: u32,
    height: u32,
    line_w: f64,
    dot_r: f64,
    base: Canvas,
}

impl<'a> Renderer<'a> {
    /// Validates `clip` and `opts` and lays the frame out.
    pub(crate) fn new(clip: &'a Clip, opts: &'a RenderOptions) -> Result<Self> {
        opts.validate()?;
        clip.validate()?;
        let p = i64::from(opts.panel_px);
        let fs = if opts.panel_px >= 200 { 2 } else { 1 };
        let pad = (p / 40).max(4);
        let has_errors = clip.frame_errors_deg.is_some() || clip.frame_errors_cm.is_some();
        let lines = if has_errors { 3 } else { 2 };
        let header_h = pad + lines * i64::from(LINE_H * fs) + pad / 2;
        let label_h = i64::from(LINE_H) + 3;
        let strip_h = if has_errors { (p / 4).max(36) } else { 0 };
        let cols = clip.tracks.len() as i64;
        let rows = opts.views.len() as i64;
        let width = cols * p;
        let height = header_h + rows * p + strip_h;
        if width > 65535 || height > 65535 {
            return Err(VizError::Invalid {
                field: "panel_px".into(),
                msg: format!("the image would be {width}×{height} pixels, over 65535"),
            });
        }
        let bounds = Bounds::of(clip);
        let area_w = (p - 2 * pad) as f64;
        let area_h = (p - label_h - 2 * pad) as f64;
        let scale = opts
            .views
            .iter()
            .map(|v| (area_w / bounds.extent(v.horizontal_axis())).min(area_h / bounds.extent(1)))
            .fold(f64::INFINITY, f64::min);
        let mut palette = vec![0u8; 3 * ix::PALETTE_LEN];
        let mut put =
            |i: u8, c: [u8; 3]| palette[3 * i as usize..3 * i as usize + 3].copy_from_slice(&c);
        put(ix::BACKGROUND, [250, 250, 247]);
        put(ix::TEXT, [28, 28, 30]);
        put(ix::FLOOR, [150, 150, 146]);
        put(ix::BORDER, [218, 218, 214]);
        put(ix::STRIP, [238, 238, 233]);
        put(ix::ANG, [52, 92, 196]);
        put(ix::POS, [196, 44, 120]);
        put(ix::MUTED, [112, 112, 112]);
        put(ix::TRANSPARENT, [255, 0, 255]);
        for (i, t) in clip.tracks.iter().enumerate() {
            for s in [Shade::Torso, Shade::Left, Shade::Right, Shade::Joint] {
                put(track_index(i, s), shade_color(t.color, s));
            }
        }
        let mut r = Renderer {
            clip,
            opts,
            palette,
            bounds,
            scale,
            fs,
            pad,
            header_h,
            label_h,
            strip_h,
            width: width as u32,
            height: height as u32,
            line_w: (opts.panel_px as f64 / 120.0).max(2.0),
            dot_r: (opts.panel_px as f64 / 90.0).max(2.0),
            base: Canvas::new(1, 1, 0),
        };
        r.base = r.background();
        Ok(r)
    }

    /// Image width, pixels.
    pub(crate) fn width(&self) -> u32 {
        self.width
    }

    /// Image height, pixels.
    pub(crate) fn height(&self) -> u32 {
        self.height
    }

    /// The palette, `[64][3]` sRGB bytes.
    pub(crate) fn palette(&self) -> &[u8] {
        &self.palette
    }

    /// Top-left corner of the panel of track `col`, view row `row`.
    pub(crate) fn panel_origin(&self, col: usize, row: usize) -> (i64, i64) {
        let p = i64::from(self.opts.panel_px);
        (col as i64 * p, self.header_h + row as i64 * p)
    }

    /// Centre of the drawing area of a panel.
    fn area_centre(&self, col: usize, row: usize) -> [f64; 2] {
        let (ox, oy) = self.panel_origin(col, row);
        let p = i64::from(self.opts.panel_px);
        let top = oy + self.label_h + self.pad;
        let bottom = oy + p - self.pad;
        [ox as f64 + p as f64 / 2.0, (top + bottom) as f64 / 2.0]
    }

    /// Image position of world point `q` in the panel of track `col`, view row `row`.
    pub(crate) fn project(&self, col: usize, row: usize, view: View, q: &[f64; 3]) -> [f64; 2] {
        let c = self.area_centre(col, row);
        let h = view.horizontal_axis();
        [
            c[0] + (q[h] - self.bounds.mid(h)) * self.scale,
            c[1] - (q[1] - self.bounds.mid(1)) * self.scale,
        ]
    }

    /// Fits `text` in `width` pixels at the header scale or smaller, truncating with `..`.
    fn fit(&self, text: &str, width: i64) -> (String, u32) {
        for s in (1..=self.fs).rev() {
            if i64::from(font::text_width(text, s)) <= width {
                return (text.to_string(), s);
            }
        }
        let mut t: Vec<char> = text.chars().collect();
        while !t.is_empty()
            && i64::from(font::text_width(&format!("{}..", String::from_iter(&t)), 1)) > width
        {
            t.pop();
        }
        (format!("{}..", String::from_iter(&t)), 1)
    }

    /// Header line `k` (0-based) with `text`, at the scale at which `widest` (the longest text
    /// this line shows in any frame) fits, so the size does not jump between frames.
    fn header_line(&self, c: &mut Canvas, k: i64, text: &str, widest: &str, colour: u8) {
        let avail = i64::from(self.width) - 2 * self.pad;
        let s = self.fit(widest, avail).1;
        let t = if i64::from(font::text_width(text, s)) <= avail {
            text.to_string()
        } else {
            self.fit(text, avail).0
        };
        let line = i64::from(LINE_H * self.fs);
        // Smaller text sits on the same baseline as full-size text would.
        let y = self.pad + k * line + i64::from((font::GLYPH_H) * (self.fs - s));
        c.text(&t, self.pad, y, s, colour);
    }

    /// Everything that does not change from frame to frame.
    fn background(&self) -> Canvas {
        let mut c = Canvas::new(self.width, self.height, ix::BACKGROUND);
        self.header_line(&mut c, 0, &self.clip.title, &self.clip.title, ix::TEXT);
        let p = i64::from(self.opts.panel_px);
        let floor_y = self.bounds.min[1];
        for (col, t) in self.clip.tracks.iter().enumerate() {
            for (row, view) in self.opts.views.iter().enumerate() {
                let (ox, oy) = self.panel_origin(col, row);
                c.outline_rect(ox, oy, ox + p, oy + p, ix::BORDER);
                let label = format!("{} · {}", t.label, view.name());
                let (label, s) = self.fit(&label, p - 2 * self.pad);
                c.text(&label, ox + self.pad, oy + 3, s.min(1), ix::MUTED);
                let fy = self.project(col, row, *view, &[0.0, floor_y, 0.0])[1] + self.dot_r;
                c.fill_rect(
                    ox + self.pad,
                    fy.round() as i64,
                    ox + p - self.pad,
                    fy.round() as i64 + 1,
                    ix::FLOOR,
                );
            }
        }
        if self.strip_h > 0 {
            self.strip_background(&mut c);
        }
        c
    }

    /// Plot area of the error strip: `(left, top, right, bottom)`, pixels.
    fn strip_area(&self) -> (f64, f64, f64, f64) {
        let top = (i64::from(self.height) - self.strip_h) as f64;
        let pad = self.pad as f64;
        (
            pad,
            top + f64::from(LINE_H) + 4.0,
            f64::from(self.width) - pad,
            f64::from(self.height) - pad / 2.0 - 1.0,
        )
    }

    /// Image x of frame `t` in the error strip.
    fn strip_x(&self, t: usize) -> f64 {
        let (l, _, r, _) = self.strip_area();
        let n = self.clip.frames();
        if n <= 1 {
            0.5 * (l + r)
        } else {
            l + (r - l) * t as f64 / (n - 1) as f64
        }
    }

    fn strip_background(&self, c: &mut Canvas) {
        let top = i64::from(self.height) - self.strip_h;
        c.fill_rect(
            0,
            top,
            i64::from(self.width),
            i64::from(self.height),
            ix::STRIP,
        );
        let (_, pt, _, pb) = self.strip_area();
        let mut label = String::new();
        let mut x = self.pad;
        let series = [
            (&self.clip.frame_errors_deg, "Ang", "°", ix::ANG),
            (&self.clip.frame_errors_cm, "Pos", " cm", ix::POS),
        ];
        for (errs, name, unit, colour) in series {
            let Some(e) = errs else { continue };
            let max = e.iter().copied().fold(0.0, f64::max);
            let text = format!("{name} max {max:.1}{unit}  ");
            c.text(&text, x, top + 3, 1, colour);
            x += i64::from(font::text_width(&text, 1)) + 6;
            label.push_str(&text);
            let y = |v: f64| {
                if max > 0.0 {
                    pb - (v / max) * (pb - pt)
                } else {
                    pb
                }
            };
            for t in 1..e.len() {
                c.line(
                    [self.strip_x(t - 1), y(e[t - 1])],
                    [self.strip_x(t), y(e[t])],
                    1.0,
                    colour,
                );
            }
            if e.len() == 1 {
                c.disc([self.strip_x(0), y(e[0])], 1.0, colour);
            }
        }
    }

    /// Header line 1 of frame `t` and the widest it gets (the last frame's).
    fn frame_line(&self, t: usize) -> (String, String) {
        let n = self.clip.frames();
        let line = |t: usize| format!("frame {t}/{n}  {:.2} s", t as f64 / self.clip.fps);
        (line(t), line(n.saturating_sub(1)))
    }

    /// Header line 2 of frame `t` (the errors) and the widest it gets (all error maxima).
    fn error_line(&self, t: usize) -> Option<(String, String)> {
        let line = |pick: &dyn Fn(&[f64]) -> f64| {
            let mut parts = Vec::new();
            if let Some(e) = &self.clip.frame_errors_deg {
                parts.push(format!("Ang {:.1}°", pick(e)));
            }
            if let Some(e) = &self.clip.frame_errors_cm {
                parts.push(format!("Pos {:.1} cm", pick(e)));
            }
            parts.join("  ")
        };
        let text = line(&|e| e[t]);
        (!text.is_empty()).then(|| (text, line(&|e| e.iter().copied().fold(0.0, f64::max))))
    }

    /// Frame `t` (a source frame index below the clip's length).
    pub(crate) fn frame(&self, t: usize) -> Canvas {
        let mut c = self.base.clone();
        let (text, widest) = self.frame_line(t);
        self.header_line(&mut c, 1, &text, &widest, ix::TEXT);
        if let Some((text, widest)) = self.error_line(t) {
            self.header_line(&mut c, 2, &text, &widest, ix::TEXT);
        }
        for (col, track) in self.clip.tracks.iter().enumerate() {
            let joints = &track.frames[t];
            for (row, view) in self.opts.views.iter().enumerate() {
                let px: [[f64; 2]; NUM_JOINTS] =
                    std::array::from_fn(|j| self.project(col, row, *view, &joints[j]));
                // Torso first, then the limbs, so arms in front of the body stay visible.
                for pass in [Shade::Torso, Shade::Right, Shade::Left] {
                    for j in 1..NUM_JOINTS {
                        if bone_shade(j) == pass {
                            let parent = PARENTS[j].expect("non-root");
                            c.line(px[parent], px[j], self.line_w, track_index(col, pass));
                        }
                    }
                }
                for q in &px {
                    c.disc(*q, self.dot_r, track_index(col, Shade::Joint));
                }
            }
        }
        if self.strip_h > 0 {
            let (_, pt, _, pb) = self.strip_area();
            let x = self.strip_x(t).floor() as i64;
            c.fill_rect(x, pt as i64 - 2, x + 1, pb.ceil() as i64 + 1, ix::TEXT);
        }
        c
    }
}

/// A grid of rendered frames: `ceil(sqrt(n))` columns, 4-px gaps of background colour.
pub(crate) fn sheet(r: &Renderer, frames: &[usize]) -> (Canvas, (u32, u32)) {
    const GAP: u32 = 4;
    let n = frames.len().max(1) as u32;
    let cols = (f64::from(n).sqrt().ceil() as u32).max(1);
    let rows = n.div_ceil(cols);
    let (w, h) = (r.width(), r.height());
    let mut c = Canvas::new(
        cols * w + (cols - 1) * GAP,
        rows * h + (rows - 1) * GAP,
        ix::BORDER,
    );
    for (k, &t) in frames.iter().enumerate() {
        let k = k as u32;
        let (gx, gy) = (k % cols, k / cols);
        c.blit(
            &r.frame(t),
            i64::from(gx * (w + GAP)),
            i64::from(gy * (h + GAP)),
        );
    }
    (c, (cols, rows))
}

/// Indexed canvas → RGB through `palette`.
pub(crate) fn to_rgb(c: &Canvas, palette: &[u8]) -> RgbImage {
    let mut data = Vec::with_capacity(c.pixels.len() * 3);
    for &i in &c.pixels {
        data.extend_from_slice(&palette[3 * i as usize..3 * i as usize + 3]);
    }
    RgbImage {
        width: c.width,
        height: c.height,
        data,
    }
}
