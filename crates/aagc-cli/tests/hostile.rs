//! Hostile and careless inputs to `aagc prepare`: each gives one clear error naming the file
//! and the limit, exit status 2 with the good inputs still written, and no panic (exit 101),
//! abort or hang. Each case prints its message (the table in the issue 14 note is this
//! output: `cargo test -p aagc-cli --test hostile -- --nocapture`).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::small_bvh;

/// `aagc prepare INPUTS --out OUT` with `env`; returns (exit code, stderr).
fn prepare(inputs: &[PathBuf], out: &Path, env: &[(&str, &str)]) -> (Option<i32>, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_aagc"))
        .arg("prepare")
        .args(inputs)
        .arg("--out")
        .arg(out)
        .envs(env.iter().copied())
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The `error:` lines of a stderr text.
fn errors(stderr: &str) -> Vec<&str> {
    stderr.lines().filter(|l| l.starts_with("error")).collect()
}

/// Prepares the good BVH beside `bad` and checks: exit 2, exactly one error line, naming
/// `bad`'s file name and containing every `want`; the good file is in the dataset.
fn one_error(case: &str, bad: &Path, want: &[&str], env: &[(&str, &str)]) {
    let dir = bad.parent().unwrap();
    let good = dir.join(format!("good_{case}.bvh"));
    std::fs::write(&good, small_bvh()).unwrap();
    let out = dir.join(format!("out_{case}"));
    let (code, stderr) = prepare(&[good, bad.to_path_buf()], &out, env);
    let errs = errors(&stderr);
    eprintln!("| {case} | exit {code:?} | {} |", errs.join(" / "));
    assert_eq!(code, Some(2), "{case}: {stderr}");
    assert_eq!(errs.len(), 1, "{case}: one error, said once: {stderr}");
    assert!(!stderr.contains("panicked"), "{case}: {stderr}");
    let name = bad.file_name().unwrap().to_string_lossy();
    for w in want.iter().copied().chain([name.as_ref()]) {
        assert!(errs[0].contains(w), "{case}: `{w}` not in {}", errs[0]);
    }
    let ds = aagc_data::pipeline::shard::Dataset::open(&out).unwrap();
    assert_eq!(ds.len(), 1, "{case}: the good file is written");
}

/// The small BVH with `Frame Time` set to `dt`.
fn bvh_with_frame_time(dt: &str) -> String {
    small_bvh().replace("Frame Time: 0.0166667", &format!("Frame Time: {dt}"))
}

#[test]
fn bvh_frame_times_outside_the_plausible_range() {
    let tmp = tempfile::tempdir().unwrap();
    for (case, dt) in [("subnormal", "1e-310"), ("1e9", "1e9"), ("100", "100")] {
        let p = tmp.path().join(format!("ft_{case}.bvh"));
        std::fs::write(&p, bvh_with_frame_time(dt)).unwrap();
        one_error(
            &format!("frame_time_{case}"),
            &p,
            &["Frame Time", "MIN_SOURCE_FPS"],
            &[],
        );
    }
}

#[test]
fn deep_and_huge_hierarchies_end_at_the_limit() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = String::from(
        "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Yrotation Xrotation\n",
    );
    let depth = 100_000;
    for j in 0..depth {
        s.push_str(&format!(
            "JOINT j{j}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Yrotation Xrotation\n"
        ));
    }
    s.push_str(&"}\n".repeat(depth + 1));
    s.push_str("MOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0\n");
    let p = tmp.path().join("deep.bvh");
    std::fs::write(&p, &s).unwrap();
    one_error("deep_hierarchy", &p, &["MAX_DEPTH"], &[]);
}

#[test]
fn absurd_positions_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let text = small_bvh();
    // The root's Y position channel of every frame becomes 1e30.
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let start = lines
        .iter()
        .position(|l| l.starts_with("Frame Time"))
        .unwrap()
        + 1;
    for l in &mut lines[start..] {
        let mut v: Vec<&str> = l.split(' ').collect();
        v[1] = "1e30";
        *l = v.join(" ");
    }
    let p = tmp.path().join("far.bvh");
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    one_error("root_1e30", &p, &["MAX_POSITION_M"], &[]);
}

/// An npz (stored, uncompressed zip) with the given `(name, npy bytes)` entries.
fn npz(path: &Path, entries: &[(&str, Vec<u8>)], deflate: bool) {
    let f = std::fs::File::create(path).unwrap();
    let mut z = zip::ZipWriter::new(f);
    let method = if deflate {
        zip::CompressionMethod::Deflated
    } else {
        zip::CompressionMethod::Stored
    };
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(method)
        .large_file(true);
    for (name, bytes) in entries {
        z.start_file(*name, opts).unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
}

/// A version-1 `.npy` with `descr`, `shape` (Python tuple text) and `data`.
fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((h.len() as u16).to_le_bytes());
    b.extend(h.as_bytes());
    b.extend(data);
    b
}

fn f64s(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// An AIST++ npz of `frames` still frames with `fps` and `scaling`.
fn aistpp(path: &Path, frames: usize, fps: f64, scaling: f64) {
    npz(
        path,
        &[
            (
                "smpl_poses.npy",
                npy(
                    "<f8",
                    &format!("({frames}, 72)"),
                    &f64s(&vec![0.0; frames * 72]),
                ),
            ),
            (
                "smpl_trans.npy",
                npy(
                    "<f8",
                    &format!("({frames}, 3)"),
                    &f64s(&vec![0.0; frames * 3]),
                ),
            ),
            ("smpl_scaling.npy", npy("<f8", "(1,)", &f64s(&[scaling]))),
            ("fps.npy", npy("<f8", "()", &f64s(&[fps]))),
        ],
        false,
    );
}

#[test]
fn npz_rates_scalings_and_shapes_that_lie() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("slow.npz");
    aistpp(&p, 120, 0.001, 1.0);
    one_error("npz_fps_0.001", &p, &["fps", "MIN_SOURCE_FPS"], &[]);
    let p = tmp.path().join("tiny.npz");
    aistpp(&p, 120, 60.0, 1e-30);
    one_error(
        "aistpp_scaling_1e-30",
        &p,
        &["smpl_scaling", "SCALING_RANGE"],
        &[],
    );
    // A header claiming (1e9, 72) float64 over 64 data bytes.
    let p = tmp.path().join("claims.npz");
    npz(
        &p,
        &[
            ("smpl_poses.npy", npy("<f8", "(1000000000, 72)", &[0u8; 64])),
            ("smpl_trans.npy", npy("<f8", "(1, 3)", &f64s(&[0.0; 3]))),
            ("smpl_scaling.npy", npy("<f8", "(1,)", &f64s(&[1.0]))),
        ],
        false,
    );
    one_error(
        "npy_shape_1e9x72",
        &p,
        &["smpl_poses", "64 data bytes"],
        &[],
    );
    // A version-2 header whose length field says 4 GiB.
    let mut v2 = npy("<f8", "(1, 72)", &f64s(&[0.0; 72]));
    v2[6] = 2;
    v2.splice(8..10, [0xff, 0xff, 0xff, 0xff]);
    let p = tmp.path().join("header.npz");
    npz(&p, &[("smpl_poses.npy", v2)], false);
    one_error(
        "npy_v2_header_4GiB",
        &p,
        &["smpl_poses", "truncated .npy header"],
        &[],
    );
}

#[test]
fn a_deflate_bomb_stops_at_the_entry_limit() {
    let tmp = tempfile::tempdir().unwrap();
    // 64 MiB of zeros deflate to ~64 KB; the limit is lowered to 16 MiB for the test (the
    // default, 1 GiB, behaves the same on a bigger bomb).
    let p = tmp.path().join("bomb.npz");
    npz(
        &p,
        &[(
            "smpl_poses.npy",
            npy("<f8", "(116508, 72)", &vec![0u8; 116_508 * 72 * 8]),
        )],
        true,
    );
    assert!(std::fs::metadata(&p).unwrap().len() < 1 << 20);
    one_error(
        "deflate_bomb",
        &p,
        &["smpl_poses", "AAGC_MAX_INPUT_BYTES"],
        &[("AAGC_MAX_INPUT_BYTES", "16777216")],
    );
}

#[cfg(unix)]
#[test]
fn folders_with_link_loops_and_fifos_are_walked_once() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    std::fs::create_dir_all(input.join("a/b")).unwrap();
    std::fs::write(input.join("a/b/walk.bvh"), small_bvh()).unwrap();
    // Two loops back up the tree, and a second link to the file.
    std::os::unix::fs::symlink(&input, input.join("a/b/up")).unwrap();
    std::os::unix::fs::symlink(input.join("a"), input.join("a/b/up2")).unwrap();
    std::os::unix::fs::symlink(input.join("a/b/walk.bvh"), input.join("again.bvh")).unwrap();
    let fifo = input.join("x.bvh");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success(),
        "mkfifo"
    );
    let out = tmp.path().join("out");
    let (code, stderr) = prepare(&[input], &out, &[]);
    eprintln!(
        "| link loops + FIFO | exit {code:?} | {} |",
        stderr
            .lines()
            .filter(|l| l.starts_with("skipped") || l.starts_with("error"))
            .collect::<Vec<_>>()
            .join(" / ")
    );
    assert_eq!(code, Some(0), "{stderr}");
    assert!(stderr.contains("x.bvh: not a regular file"), "{stderr}");
    let ds = aagc_data::pipeline::shard::Dataset::open(&out).unwrap();
    assert_eq!(ds.len(), 1, "the file is prepared once: {stderr}");
}
