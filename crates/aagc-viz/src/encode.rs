//! GIF and PNG encoding of rendered canvases.

use crate::canvas::Canvas;
use crate::render::{Renderer, ix};
use std::borrow::Cow;

/// The changed rectangle of `cur` against `prev`: `(x0, y0, x1, y1)` half-open, or `None`.
fn changed_rect(prev: &Canvas, cur: &Canvas) -> Option<(u32, u32, u32, u32)> {
    let w = cur.width as usize;
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (y, (a, b)) in prev
        .pixels
        .chunks_exact(w)
        .zip(cur.pixels.chunks_exact(w))
        .enumerate()
    {
        if a == b {
            continue;
        }
        let first = a
            .iter()
            .zip(b)
            .position(|(p, q)| p != q)
            .expect("rows differ");
        let last = w
            - 1
            - a.iter()
                .rev()
                .zip(b.iter().rev())
                .position(|(p, q)| p != q)
                .expect("rows differ");
        x0 = x0.min(first);
        x1 = x1.max(last + 1);
        y0 = y0.min(y);
        y1 = y + 1;
    }
    (x0 != usize::MAX).then_some((x0 as u32, y0 as u32, x1 as u32, y1 as u32))
}

/// The GIF of frames `idx` of `r`: global palette, loops forever, `delays_cs[k]` for frame k; frames
/// after the first hold only the changed rectangle, unchanged pixels transparent.
pub(crate) fn gif_bytes(
    r: &Renderer,
    idx: &[usize],
    delays_cs: &[u16],
) -> std::result::Result<Vec<u8>, String> {
    let (w, h) = (r.width() as u16, r.height() as u16);
    let mut out = Vec::new();
    {
        let mut enc = gif::Encoder::new(&mut out, w, h, r.palette()).map_err(|e| e.to_string())?;
        enc.set_repeat(gif::Repeat::Infinite)
            .map_err(|e| e.to_string())?;
        let mut prev: Option<Canvas> = None;
        for (&t, &delay) in idx.iter().zip(delays_cs) {
            let cur = r.frame(t);
            let mut frame = match &prev {
                None => gif::Frame {
                    width: w,
                    height: h,
                    buffer: Cow::Borrowed(&cur.pixels),
                    ..gif::Frame::default()
                },
                Some(p) => {
                    let (x0, y0, x1, y1) = changed_rect(p, &cur).unwrap_or((0, 0, 1, 1));
                    let mut buf = Vec::with_capacity(((x1 - x0) * (y1 - y0)) as usize);
                    for y in y0..y1 {
                        let row = (y * cur.width) as usize;
                        for x in x0..x1 {
                            let i = row + x as usize;
                            buf.push(if p.pixels[i] == cur.pixels[i] {
                                ix::TRANSPARENT
                            } else {
                                cur.pixels[i]
                            });
                        }
                    }
                    gif::Frame {
                        left: x0 as u16,
                        top: y0 as u16,
                        width: (x1 - x0) as u16,
                        height: (y1 - y0) as u16,
                        transparent: Some(ix::TRANSPARENT),
                        buffer: Cow::Owned(buf),
                        ..gif::Frame::default()
                    }
                }
            };
            frame.delay = delay;
            frame.dispose = gif::DisposalMethod::Keep;
            enc.write_frame(&frame).map_err(|e| e.to_string())?;
            prev = Some(cur);
        }
    }
    Ok(out)
}

/// An 8-bit indexed PNG of `c` with `palette` (`[n][3]` sRGB bytes).
pub(crate) fn png_bytes(c: &Canvas, palette: &[u8]) -> std::result::Result<Vec<u8>, String> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, c.width, c.height);
        enc.set_color(png::ColorType::Indexed);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_palette(palette.to_vec());
        enc.set_compression(png::Compression::High);
        let mut w = enc.write_header().map_err(|e| e.to_string())?;
        w.write_image_data(&c.pixels).map_err(|e| e.to_string())?;
        w.finish().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changed_rect_bounds_exactly_the_differences() {
        let a = Canvas::new(10, 8, 0);
        assert_eq!(changed_rect(&a, &a), None);
        let mut b = a.clone();
        b.set(2, 3, 1);
        b.set(7, 5, 1);
        assert_eq!(changed_rect(&a, &b), Some((2, 3, 8, 6)));
    }
}
