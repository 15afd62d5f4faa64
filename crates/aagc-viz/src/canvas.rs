//! An indexed-colour raster (one palette index per pixel) with the few primitives the renderer
//! needs: filled rectangles, thick line segments, filled discs and bitmap text.
//!
//! Image coordinates: x to the right, y **down**, origin at the top-left corner; pixel `(x, y)`
//! covers `[x, x + 1) × [y, y + 1)` and its centre is `(x + 0.5, y + 0.5)`. Primitives take
//! continuous coordinates and set every pixel whose centre lies inside the shape (no
//! anti-aliasing, so the image keeps a small fixed palette). Anything outside the canvas is
//! clipped.

use crate::font;

/// An indexed-colour image, row-major, `width × height` palette indices.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Canvas {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Palette indices, row-major, `[height][width]`.
    pub pixels: Vec<u8>,
}

impl Canvas {
    /// A canvas filled with palette index `fill`.
    pub fn new(width: u32, height: u32, fill: u8) -> Self {
        Canvas {
            width,
            height,
            pixels: vec![fill; width as usize * height as usize],
        }
    }

    /// The index at `(x, y)`, or `None` outside the canvas.
    pub fn get(&self, x: i64, y: i64) -> Option<u8> {
        self.inside(x, y)
            .then(|| self.pixels[y as usize * self.width as usize + x as usize])
    }

    fn inside(&self, x: i64, y: i64) -> bool {
        x >= 0 && y >= 0 && x < i64::from(self.width) && y < i64::from(self.height)
    }

    /// Sets `(x, y)` to `c` (ignored outside the canvas).
    pub fn set(&mut self, x: i64, y: i64, c: u8) {
        if self.inside(x, y) {
            let w = self.width as usize;
            self.pixels[y as usize * w + x as usize] = c;
        }
    }

    /// Fills the pixels `x0 ≤ x < x1`, `y0 ≤ y < y1`.
    pub fn fill_rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: u8) {
        let (w, h) = (i64::from(self.width), i64::from(self.height));
        for y in y0.max(0)..y1.min(h) {
            for x in x0.max(0)..x1.min(w) {
                self.pixels[y as usize * w as usize + x as usize] = c;
            }
        }
    }

    /// A one-pixel rectangle outline around `x0 ≤ x < x1`, `y0 ≤ y < y1`.
    pub fn outline_rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: u8) {
        self.fill_rect(x0, y0, x1, y0 + 1, c);
        self.fill_rect(x0, y1 - 1, x1, y1, c);
        self.fill_rect(x0, y0, x0 + 1, y1, c);
        self.fill_rect(x1 - 1, y0, x1, y1, c);
    }

    /// The segment from `a` to `b` with thickness `width` (pixels whose centre is within
    /// `width / 2` of the segment; round caps).
    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], width: f64, c: u8) {
        let r = width / 2.0;
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dy * dy;
        let x0 = (a[0].min(b[0]) - r).floor() as i64;
        let x1 = (a[0].max(b[0]) + r).ceil() as i64;
        let y0 = (a[1].min(b[1]) - r).floor() as i64;
        let y1 = (a[1].max(b[1]) + r).ceil() as i64;
        let (w, h) = (i64::from(self.width), i64::from(self.height));
        for y in y0.max(0)..=y1.min(h - 1) {
            for x in x0.max(0)..=x1.min(w - 1) {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let t = if len2 > 0.0 {
                    (((px - a[0]) * dx + (py - a[1]) * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (qx, qy) = (a[0] + t * dx - px, a[1] + t * dy - py);
                if qx * qx + qy * qy <= r * r {
                    self.pixels[y as usize * w as usize + x as usize] = c;
                }
            }
        }
    }

    /// A filled disc of radius `r` around `centre`.
    pub fn disc(&mut self, centre: [f64; 2], r: f64, c: u8) {
        self.line(centre, centre, 2.0 * r, c);
    }

    /// `text` in the built-in font with its top-left corner at `(x, y)`, font pixels of
    /// `scale × scale`.
    pub fn text(&mut self, text: &str, x: i64, y: i64, scale: u32, c: u8) {
        font::for_each_pixel(text, x, y, scale, |px, py| self.set(px, py, c));
    }

    /// Copies `src` onto this canvas with its top-left corner at `(x, y)`.
    pub fn blit(&mut self, src: &Canvas, x: i64, y: i64) {
        for sy in 0..i64::from(src.height) {
            for sx in 0..i64::from(src.width) {
                let c = src.pixels[sy as usize * src.width as usize + sx as usize];
                self.set(x + sx, y + sy, c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(c: &Canvas, v: u8) -> usize {
        c.pixels.iter().filter(|&&p| p == v).count()
    }

    #[test]
    fn a_horizontal_two_pixel_line_covers_exactly_its_rows() {
        // From (2, 5) to (12, 5), width 2: pixel centres with |y + 0.5 − 5| ≤ 1 → rows 4 and 5;
        // columns: centres within the segment or its round caps of radius 1.
        let mut c = Canvas::new(20, 10, 0);
        c.line([2.0, 5.0], [12.0, 5.0], 2.0, 7);
        for y in 0..10 {
            for x in 0..20 {
                let inside = (y == 4 || y == 5) && (2..12).contains(&x);
                if inside {
                    assert_eq!(c.get(x, y), Some(7), "({x}, {y})");
                }
                if !(3..=6).contains(&y) || !(1..=12).contains(&x) {
                    assert_eq!(c.get(x, y), Some(0), "({x}, {y})");
                }
            }
        }
        // 2 rows × (10 interior columns + one cap column at each end: the centres (1.5, 4.5)
        // and (12.5, 5.5) are 0.71 px from an end point, within the radius 1).
        assert_eq!(count(&c, 7), 24);
        assert_eq!(c.get(1, 4), Some(7));
        assert_eq!(c.get(12, 5), Some(7));
        assert_eq!(c.get(0, 4), Some(0));
        assert_eq!(c.get(13, 5), Some(0));
    }

    #[test]
    fn a_diagonal_line_passes_through_its_end_points_and_midpoint() {
        let mut c = Canvas::new(40, 40, 0);
        c.line([5.0, 5.0], [35.0, 25.0], 2.0, 3);
        for (x, y) in [(5, 5), (20, 15), (34, 24)] {
            assert_eq!(c.get(x, y), Some(3), "({x}, {y})");
        }
        // Far from the line (distance > 4 px): untouched.
        for (x, y) in [(5, 20), (30, 5), (20, 25)] {
            assert_eq!(c.get(x, y), Some(0), "({x}, {y})");
        }
    }

    #[test]
    fn disc_area_is_close_to_pi_r_squared_and_clipping_is_safe() {
        const AREA_TOL: f64 = 0.1;
        let mut c = Canvas::new(50, 50, 0);
        c.disc([25.0, 25.0], 10.0, 1);
        let area = count(&c, 1) as f64;
        let want = std::f64::consts::PI * 100.0;
        assert!((area - want).abs() / want < AREA_TOL, "{area} vs {want}");
        // Shapes partly or wholly off the canvas do not panic.
        c.line([-100.0, -5.0], [200.0, 60.0], 3.0, 2);
        c.disc([-50.0, 25.0], 5.0, 2);
        c.fill_rect(-10, -10, 5, 5, 4);
        assert_eq!(c.get(0, 0), Some(4));
        assert_eq!(c.get(-1, 0), None);
    }

    #[test]
    fn text_sets_glyph_pixels_and_blit_copies() {
        let mut c = Canvas::new(30, 10, 0);
        c.text("-", 1, 1, 1, 5);
        // `-` is row 3 of the glyph, columns 0..5.
        for x in 1..6 {
            assert_eq!(c.get(x, 4), Some(5));
        }
        assert_eq!(count(&c, 5), 5);
        let mut big = Canvas::new(40, 20, 9);
        big.blit(&c, 3, 2);
        assert_eq!(big.get(4, 6), Some(5));
        assert_eq!(big.get(2, 2), Some(9));
        assert_eq!(big.get(3, 2), Some(0));
    }
}
