//! End-to-end tests of `aagc render`: a prepared procedural dataset and an untrained exported
//! model, and the real recording of `../shared/data` when it is there. The GIF is decoded with
//! the `gif` crate and the PNG header is read by hand, independently of `aagc-viz`.

mod common;
use common::{aagc, fails, ok, s};

use std::path::{Path, PathBuf};

/// Panel side `aagc render` uses by default, pixels.
const PANEL_PX: u32 = 240;

/// `(width, height, frames, loops forever)` of a GIF, by the `gif` decoder.
fn decode_gif(path: &Path) -> (u16, u16, usize, bool) {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::Indexed);
    let mut d = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let mut frames = 0;
    while d.read_next_frame().unwrap().is_some() {
        frames += 1;
    }
    (
        d.width(),
        d.height(),
        frames,
        d.repeat() == gif::Repeat::Infinite,
    )
}

/// `(width, height)` from a PNG's signature and IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    assert_eq!(&b[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

/// A dataset of one minute of procedural motion and an untrained small model in `dir`.
fn prepare(dir: &Path) -> (PathBuf, PathBuf) {
    let (data, model) = (dir.join("prep"), dir.join("small.onnx"));
    ok(&aagc(&["prepare", "--out", s(&data)]));
    ok(&aagc(&["export", "--preset", "small", "-o", s(&model)]));
    (data, model)
}

#[test]
fn render_a_prepared_sequence_and_a_recording() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, model) = prepare(tmp.path());
    let gif_path = tmp.path().join("pics/seq.gif");
    let out = ok(&aagc(&[
        "render",
        "--model",
        s(&model),
        "--data",
        s(&data),
        "--sequence",
        "proc-s1-0001",
        "--out",
        s(&gif_path),
        "--frames",
        "20",
        "--stride",
        "3",
    ]));
    println!("{out}");
    let (w, h, frames, looping) = decode_gif(&gif_path);
    assert_eq!(frames, 20);
    assert!(looping);
    // Ground truth | prediction: two columns of panels, two rows of views plus header.
    assert_eq!(u32::from(w), 2 * PANEL_PX);
    assert!(u32::from(h) > 2 * PANEL_PX, "height {h}");
    assert!(
        out.contains(&format!("wrote {}", gif_path.display())),
        "{out}"
    );
    // The sheet defaults to the GIF's name with .png: 6 frames in a 3 × 2 grid of GIF frames.
    let sheet = gif_path.with_extension("png");
    let (sw, sh) = png_size(&sheet);
    assert_eq!(sw, 3 * u32::from(w) + 2 * 4);
    assert_eq!(sh, 2 * u32::from(h) + 4);
    assert!(out.contains(&format!("wrote {}", sheet.display())), "{out}");

    // The printed Ang/Pos Err of the sequence equal `aagc infer`'s on the same sequence.
    let infer = ok(&aagc(&[
        "infer",
        "--model",
        s(&model),
        "--input",
        s(&data),
        "--sequence",
        "proc-s1-0001",
        "--out",
        s(&tmp.path().join("pred.npz")),
    ]));
    let row: Vec<&str> = infer
        .lines()
        .find(|l| l.starts_with("proc-s1-0001"))
        .unwrap()
        .split_whitespace()
        .collect();
    let (ang, pos) = (row[3], row[4]);
    assert!(
        out.contains(&format!("Ang Err {ang}°, Pos Err {pos} cm")),
        "render: {out}\ninfer: {infer}"
    );

    // Unknown or missing sequence: the error lists the names.
    let e = fails(&aagc(&[
        "render",
        "--model",
        s(&model),
        "--data",
        s(&data),
        "--sequence",
        "nope",
        "--out",
        s(&tmp.path().join("x.gif")),
    ]));
    assert!(
        e.contains("no sequence `nope`") && e.contains("proc-s1-0000, proc-s1-0001"),
        "{e}"
    );
    let e = fails(&aagc(&[
        "render",
        "--model",
        s(&model),
        "--data",
        s(&data),
        "--out",
        s(&tmp.path().join("x.gif")),
    ]));
    assert!(
        e.contains("--sequence") && e.contains("proc-s1-0000"),
        "{e}"
    );
    assert!(!tmp.path().join("x.gif").exists());

    // The real recording (no ground truth), streamed, with an explicit sheet path.
    let Some(data) = aagc_testkit::shared_data() else {
        return;
    };
    let rec = data.join("imu/transpose_example");
    let (rec_gif, rec_sheet) = (tmp.path().join("rec.gif"), tmp.path().join("rec_sheet.png"));
    let out = ok(&aagc(&[
        "render",
        "--model",
        s(&model),
        "--data",
        s(&rec),
        "--out",
        s(&rec_gif),
        "--sheet",
        s(&rec_sheet),
        "--frames",
        "12",
        "--lookahead",
        "3",
    ]));
    println!("{out}");
    assert!(
        out.contains("1760 frames") && out.contains("no ground truth"),
        "{out}"
    );
    let (w, _, frames, _) = decode_gif(&rec_gif);
    assert_eq!(frames, 12);
    assert_eq!(u32::from(w), PANEL_PX, "the prediction alone: one column");
    assert!(png_size(&rec_sheet).0 > 0);
    let e = fails(&aagc(&[
        "render",
        "--model",
        s(&model),
        "--data",
        s(&rec),
        "--sequence",
        "x",
        "--out",
        s(&tmp.path().join("y.gif")),
    ]));
    assert!(e.contains("recording folder"), "{e}");
}
