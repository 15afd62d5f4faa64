//! Replays the inputs that crashed the fuzz targets (`fuzz/`, `tools/fuzz`) on stable: every
//! file in `tests/fuzz-regressions/<target>/` goes through the same code as that fuzz target
//! (`fuzz/src/lib.rs`, included below) and must return, with `Ok` or `Err`, without panicking,
//! aborting or hanging (each input runs in a child process with a time limit). A target folder
//! that exists must hold at least one file, and every folder must name a target.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The fuzz targets' bodies, shared with `fuzz/fuzz_targets/*.rs` (the C ABI target needs
/// `unsafe`; some helpers only serve the fuzz crate).
#[allow(unsafe_code, dead_code)]
#[path = "../../fuzz/src/lib.rs"]
mod fuzz_shared;

/// Target name and its body.
type Target = (&'static str, fn(&[u8]));

/// Every fuzz target.
const TARGETS: [Target; 8] = [
    ("bvh", fuzz_shared::bvh),
    ("asf_amc", fuzz_shared::asf_amc),
    ("npy", fuzz_shared::npy),
    ("npz", fuzz_shared::npz),
    ("pickle", fuzz_shared::pickle),
    ("jointmap", fuzz_shared::jointmap),
    ("onnx_model", fuzz_shared::onnx_model),
    ("ffi_push", fuzz_shared::ffi_push),
];

fn regressions() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz-regressions")
}

/// The files of `tests/fuzz-regressions/<target>/`, sorted (none when the folder is absent).
fn inputs(target: &str) -> Vec<PathBuf> {
    let dir = regressions().join(target);
    if !dir.exists() {
        return Vec::new();
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(
        !files.is_empty(),
        "{} exists but holds no input: add the minimised crash input or remove the folder",
        dir.display()
    );
    files
}

/// Set in the child process that replays one input: the file.
const REPLAY_FILE: &str = "AAGC_FUZZ_REPLAY_FILE";
/// Seconds one input may take (default 120: a debug build, slower than the fuzzer's).
const REPLAY_TIMEOUT: &str = "AAGC_FUZZ_REPLAY_TIMEOUT_S";
/// Address space of the child in MiB (default 2048, as the fuzzer's `-rss_limit_mb`; 0: no
/// limit), so that an input that makes the library allocate gigabytes fails here too.
const REPLAY_MEMORY: &str = "AAGC_FUZZ_REPLAY_MEMORY_MB";

/// Runs `body` on every input of `target`, each in a child process (this test binary, running
/// only test `test_name`, with [`REPLAY_FILE`] set, under a memory limit), so that an abort
/// (allocation failure), a hang or running out of memory fails naming the input instead of
/// ending the whole test binary; fails naming every input whose child did not end
/// successfully in time.
fn replay(target: &str, test_name: &str, body: fn(&[u8])) {
    if let Some(f) = std::env::var_os(REPLAY_FILE) {
        let f = PathBuf::from(f);
        let data = std::fs::read(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        body(&data);
        return;
    }
    let timeout = std::env::var(REPLAY_TIMEOUT)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(120u64);
    let memory_mb = std::env::var(REPLAY_MEMORY)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2048u64);
    let exe = std::env::current_exe().expect("the test binary");
    let files = inputs(target);
    let mut failed = Vec::new();
    for f in &files {
        let start = Instant::now();
        // `sh` sets the limit (`ulimit -v`, KiB), then becomes the test binary.
        let limit = if memory_mb == 0 {
            "unlimited".to_string()
        } else {
            (memory_mb * 1024).to_string()
        };
        let mut child = Command::new("sh")
            .args(["-c", "ulimit -v \"$0\" && exec \"$@\"", &limit])
            .arg(&exe)
            .args([test_name, "--exact", "--nocapture", "--test-threads=1"])
            .env(REPLAY_FILE, f)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn the test binary");
        // Read stderr on a thread so that a chatty child cannot block on a full pipe.
        let mut stderr = child.stderr.take().expect("piped stderr");
        let reader = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = stderr.read_to_string(&mut s);
            s
        });
        let status = loop {
            if let Some(st) = child.try_wait().expect("wait for the child") {
                break Some(st);
            }
            if start.elapsed() > Duration::from_secs(timeout) {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let err = reader.join().unwrap_or_default();
        let why = match status {
            Some(st) if st.success() => continue,
            Some(st) => format!("{st}"),
            None => format!("no result after {timeout} s (set {REPLAY_TIMEOUT} to wait longer)"),
        };
        // The panic message, or the last lines (an abort's message, a sanitizer's report).
        let detail: Vec<&str> = match err.lines().position(|l| l.contains("panicked at")) {
            Some(i) => err.lines().skip(i).take(3).collect(),
            None => {
                let lines: Vec<&str> = err.lines().collect();
                lines[lines.len().saturating_sub(3)..].to_vec()
            }
        };
        failed.push(format!(
            "{}: {why}\n    {}",
            f.display(),
            detail.join("\n    ")
        ));
    }
    assert!(
        failed.is_empty(),
        "{} of {} {target} regression input(s) failed:\n{}",
        failed.len(),
        files.len(),
        failed.join("\n")
    );
}

fn replay_named(name: &str) {
    let (_, body) = TARGETS
        .iter()
        .find(|(t, _)| *t == name)
        .expect("a known target");
    replay(name, &format!("{name}_regressions"), *body);
}

#[test]
fn every_regression_folder_is_a_target() {
    let Ok(dirs) = std::fs::read_dir(regressions()) else {
        return;
    };
    for d in dirs {
        let d = d.expect("directory entry").path();
        let name = d.file_name().expect("name").to_string_lossy().into_owned();
        assert!(
            d.is_dir() && TARGETS.iter().any(|(t, _)| *t == name),
            "{}: not a fuzz target folder (targets: {})",
            d.display(),
            TARGETS.map(|(t, _)| t).join(", ")
        );
        inputs(&name);
    }
}

#[test]
fn bvh_regressions() {
    replay_named("bvh");
}

#[test]
fn asf_amc_regressions() {
    replay_named("asf_amc");
}

#[test]
fn npy_regressions() {
    replay_named("npy");
}

#[test]
fn npz_regressions() {
    replay_named("npz");
}

#[test]
fn pickle_regressions() {
    replay_named("pickle");
}

#[test]
fn jointmap_regressions() {
    replay_named("jointmap");
}

#[test]
fn onnx_model_regressions() {
    replay_named("onnx_model");
}

#[test]
fn ffi_push_regressions() {
    replay_named("ffi_push");
}
