//! onnxruntime beside our runtime: finding a Python that has it, and timing it in a child
//! process on the same ONNX bytes and input ([`ORT_SCRIPT`]).
//!
//! Looked up as `$AAGC_PYTHON`, then `./.venv/bin/python` (relative to the working
//! directory), then `python3` ([`python_candidates`]); the first that imports numpy and
//! onnxruntime is used ([`find_onnxruntime`]). It gets the model bytes, the input and our
//! output on stdin (nothing is written to disk) and runs with 1 intra-op and 1 inter-op
//! thread, sequential execution, CPU provider, graph optimisation level "all" or "disabled"
//! ([`OrtLevel`]).

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use serde_json::Value;

use crate::error::{EvalError, Result};

/// The Python used for onnxruntime.
#[derive(Clone, Debug)]
pub struct Ort {
    /// The program.
    pub python: PathBuf,
    /// `onnxruntime.__version__`.
    pub version: String,
}

/// onnxruntime's graph optimisation level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OrtLevel {
    /// `ORT_ENABLE_ALL` (what a user gets by default).
    All,
    /// `ORT_DISABLE_ALL`: the graph as exported.
    Disabled,
}

impl OrtLevel {
    /// The script's argument and the table's word: `all` or `disabled`.
    pub fn name(self) -> &'static str {
        match self {
            OrtLevel::All => "all",
            OrtLevel::Disabled => "disabled",
        }
    }
}

/// The embedded onnxruntime timing script. Without arguments it prints
/// `{"version": …}` (the probe); with `FRAMES SECONDS MAX_RUNS LEVEL TOL` it reads from stdin the
/// input `imu [FRAMES, 15, 12]` (f32 little-endian), our output `pose [FRAMES, 15, 9]`, then the
/// ONNX bytes, runs the model once (warm-up) with graph optimisation LEVEL (`all` or
/// `disabled`) and compares its output with ours **before timing**: a difference above TOL (or
/// a non-finite one) prints `{"mismatch": …}` and exits with status 4, untimed. Otherwise it
/// times `InferenceSession.run` for at least SECONDS (at least once, at most MAX_RUNS) and
/// prints one JSON object. Exit status 3 (and `{"error": …}`) when numpy or onnxruntime cannot
/// be imported.
pub const ORT_SCRIPT: &str = r#"
import json, sys, time
try:
    import numpy as np
    import onnxruntime as ort
except Exception as e:
    print(json.dumps({"error": "%s: %s" % (type(e).__name__, e)}))
    sys.exit(3)
if len(sys.argv) < 4:
    print(json.dumps({"version": ort.__version__}))
    sys.exit(0)
frames, seconds, max_runs = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
level, tol = sys.argv[4], float(sys.argv[5])
data = sys.stdin.buffer.read()
nx, ny = frames * 15 * 12, frames * 15 * 9
x = np.frombuffer(data, dtype="<f4", count=nx).reshape(frames, 15, 12)
ours = np.frombuffer(data, dtype="<f4", count=ny, offset=4 * nx).reshape(frames, 15, 9)
opts = ort.SessionOptions()
opts.intra_op_num_threads = 1
opts.inter_op_num_threads = 1
opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
opts.graph_optimization_level = {
    "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
    "disabled": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
}[level]
session = ort.InferenceSession(data[4 * (nx + ny):], opts, providers=["CPUExecutionProvider"])
pose = session.run(["pose"], {"imu": x})[0]
diff = float(np.max(np.abs(pose - ours))) if pose.size else 0.0
if not diff <= tol:
    finite = diff == diff and abs(diff) != float("inf")
    print(json.dumps({"version": ort.__version__, "mismatch": diff if finite else str(diff)}))
    sys.exit(4)
times, start = [], time.perf_counter()
while not times or (len(times) < max_runs and time.perf_counter() - start < seconds):
    t = time.perf_counter()
    session.run(["pose"], {"imu": x})
    times.append(time.perf_counter() - t)
peak = None
try:
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            peak = float(line.split()[1]) / 1024.0
except OSError:
    pass
print(json.dumps({"version": ort.__version__, "runs": len(times), "seconds": sum(times),
                  "max_abs_diff": diff, "peak_mb": peak}))
"#;

/// Where onnxruntime is looked for, in order: `(what the table calls it, program)`; `None` as
/// program when the candidate is not set.
pub fn python_candidates() -> Vec<(String, Option<PathBuf>)> {
    let env = std::env::var_os("AAGC_PYTHON").filter(|v| !v.is_empty());
    vec![
        (
            match &env {
                Some(v) => format!("$AAGC_PYTHON={}", v.to_string_lossy()),
                None => "$AAGC_PYTHON".to_string(),
            },
            env.map(PathBuf::from),
        ),
        (
            "./.venv/bin/python".to_string(),
            Some(PathBuf::from("./.venv/bin/python")),
        ),
        ("python3".to_string(), Some(PathBuf::from("python3"))),
    ]
}

/// The last non-empty line of a text, for error notes.
fn last_line(s: &str) -> &str {
    s.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .trim()
}

/// The first candidate that imports numpy and onnxruntime, or what each one said.
pub fn find_onnxruntime(
    candidates: &[(String, Option<PathBuf>)],
) -> std::result::Result<Ort, Vec<String>> {
    find_python(candidates, ORT_SCRIPT).map(|(python, version)| Ort { python, version })
}

/// The first candidate on which `script`, run without arguments, succeeds and prints
/// `{"version": …}`: the program and that version; else what each candidate said (the
/// script's `{"error": …}`, or the last line of its stderr).
pub(crate) fn find_python(
    candidates: &[(String, Option<PathBuf>)],
    script: &str,
) -> std::result::Result<(PathBuf, String), Vec<String>> {
    let mut searched = Vec::new();
    for (name, program) in candidates {
        let Some(program) = program else {
            searched.push(format!("{name} unset"));
            continue;
        };
        if program.components().count() > 1 && !program.exists() {
            searched.push(format!("{name}: missing"));
            continue;
        }
        match Command::new(program)
            .args(["-c", script])
            .stdin(Stdio::null())
            .output()
        {
            Err(e) => searched.push(format!("{name}: {e}")),
            Ok(out) => {
                let stdout = String::from_utf8_lossy(&out.stdout);
                let v: Option<Value> = serde_json::from_str(last_line(&stdout)).ok();
                match v.as_ref().and_then(|v| v["version"].as_str()) {
                    Some(version) if out.status.success() => {
                        return Ok((program.clone(), version.to_string()));
                    }
                    _ => {
                        let why = v
                            .as_ref()
                            .and_then(|v| v["error"].as_str())
                            .map(str::to_string)
                            .unwrap_or_else(|| {
                                let err = String::from_utf8_lossy(&out.stderr);
                                format!("{} ({})", last_line(&err), out.status)
                            });
                        searched.push(format!("{name}: {why}"));
                    }
                }
            }
        }
    }
    Err(searched)
}

/// What a peer's child process printed: its JSON line on success, or the reason it failed.
pub(crate) enum ChildResult {
    /// Exit status 0 and a JSON last line.
    Done(Value),
    /// Exit status 4 with a JSON last line holding `mismatch`: the peer disagrees with us.
    Mismatch(Value),
}

/// Runs `script` on `python` with `args`, `payload` on stdin; `fail` makes the error of a
/// child that could not run, failed otherwise or printed no JSON.
pub(crate) fn run_child(
    python: &std::path::Path,
    script: &str,
    args: &[String],
    payload: Vec<u8>,
    fail: &dyn Fn(String) -> EvalError,
) -> Result<ChildResult> {
    let mut child = Command::new(python)
        .args(["-c", script])
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| fail(format!("could not be started: {e}")))?;
    let mut stdin = child.stdin.take().expect("piped stdin");
    // Written from a thread: the child may fail and write to stderr before reading it all.
    let writer = std::thread::spawn(move || stdin.write_all(&payload));
    let out = child
        .wait_with_output()
        .map_err(|e| fail(format!("could not be waited for: {e}")))?;
    let written = writer.join().expect("stdin writer");
    let stdout = String::from_utf8_lossy(&out.stdout);
    if out.status.code() == Some(4)
        && let Ok(v) = serde_json::from_str::<Value>(last_line(&stdout))
        && !v["mismatch"].is_null()
    {
        return Ok(ChildResult::Mismatch(v));
    }
    if !out.status.success() {
        return Err(fail(format!(
            "failed, {}: {}",
            out.status,
            last_line(&String::from_utf8_lossy(&out.stderr))
        )));
    }
    written.map_err(|e| fail(format!("did not read its input from stdin: {e}")))?;
    serde_json::from_str(last_line(&stdout))
        .map(ChildResult::Done)
        .map_err(|_| fail(format!("printed no JSON: {stdout}")))
}

/// A mismatch value for a message: a number as `1.234e-5`, anything else (`"nan"`) as JSON.
pub(crate) fn mismatch_text(v: &Value) -> String {
    match v {
        Value::Number(d) => format!("{:.3e}", d.as_f64().unwrap_or(f64::NAN)),
        d => d.to_string(),
    }
}

/// Figures of onnxruntime on one model.
#[derive(Clone, Debug)]
pub struct OrtRow {
    /// Frames per second (frames × timed runs / their total wall time).
    pub frames_per_s: f64,
    /// Timed runs.
    pub runs: u64,
    /// `max |ours − onnxruntime|` over the output.
    pub max_abs_diff: f64,
    /// The child's peak resident set, MB, when it could read it.
    pub peak_mb: Option<f64>,
}

/// Runs [`ORT_SCRIPT`] on the ONNX `bytes` with input `x [frames, 15, 12]` and our output
/// `ours [frames, 15, 9]`: compared first (an error, [`EvalError::Check`], when they differ by
/// more than `tol`, before anything is timed), then timed for at least `seconds` (at least
/// once, at most `max_runs`).
pub fn ort_offline(
    ort: &Ort,
    bytes: &[u8],
    x: &[f32],
    ours: &[f32],
    frames: usize,
    (seconds, max_runs): (f64, usize),
    level: OrtLevel,
    tol: f64,
) -> Result<OrtRow> {
    let fail = |msg: String| EvalError::Peer {
        peer: "onnxruntime",
        python: ort.python.clone(),
        msg,
    };
    let max_runs = max_runs.min(1 << 30).to_string();
    let args = [
        frames.to_string(),
        seconds.to_string(),
        max_runs,
        level.name().to_string(),
        tol.to_string(),
    ];
    let mut payload = Vec::with_capacity(4 * (x.len() + ours.len()) + bytes.len());
    for v in x.iter().chain(ours) {
        payload.extend_from_slice(&v.to_le_bytes());
    }
    payload.extend_from_slice(bytes);
    let v = match run_child(&ort.python, ORT_SCRIPT, &args, payload, &fail)? {
        ChildResult::Done(v) => v,
        ChildResult::Mismatch(v) => {
            return Err(EvalError::Check(format!(
                "onnxruntime {} (optimisation {}) and our runtime give different outputs on \
                 the same model and input: max |Δ| {} > {tol:.0e}; nothing was timed",
                ort.version,
                level.name(),
                mismatch_text(&v["mismatch"])
            )));
        }
    };
    let (Some(runs), Some(seconds), Some(diff)) = (
        v["runs"].as_u64(),
        v["seconds"].as_f64(),
        v["max_abs_diff"].as_f64(),
    ) else {
        return Err(fail(format!(
            "printed JSON without runs, seconds or max_abs_diff: {v}"
        )));
    };
    Ok(OrtRow {
        frames_per_s: (runs as f64 * frames as f64) / seconds,
        runs,
        max_abs_diff: diff,
        peak_mb: v["peak_mb"].as_f64(),
    })
}

/// A stand-in "python" for the peers' tests: a shell script that reads stdin, prints `line`
/// and exits with `status`.
#[cfg(all(test, unix))]
pub(crate) fn fake_program(dir: &std::path::Path, status: i32, line: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let path = dir.join(format!("python-{status}"));
    let script = format!("#!/bin/sh\ncat > /dev/null\necho '{line}'\nexit {status}\n");
    std::fs::write(&path, script).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    path
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_pythons_are_listed() {
        let candidates = vec![
            ("$AAGC_PYTHON".to_string(), None),
            (
                "./no-such-dir/bin/python".to_string(),
                Some(PathBuf::from("./no-such-dir/bin/python")),
            ),
            (
                "no-such-python-aagc".to_string(),
                Some(PathBuf::from("no-such-python-aagc")),
            ),
        ];
        let searched = find_onnxruntime(&candidates).unwrap_err();
        assert_eq!(searched.len(), 3, "{searched:?}");
        assert_eq!(searched[0], "$AAGC_PYTHON unset");
        assert_eq!(searched[1], "./no-such-dir/bin/python: missing");
        assert!(
            searched[2].starts_with("no-such-python-aagc: "),
            "{searched:?}"
        );
    }

    /// A stand-in "python" that answers the timing script as onnxruntime's child does on a
    /// mismatch (status 4 and `{"mismatch": …}`), or with a normal timing line.
    #[cfg(unix)]
    fn fake_python(dir: &std::path::Path, status: i32, line: &str) -> Ort {
        Ort {
            python: fake_program(dir, status, line),
            version: "fake".into(),
        }
    }

    #[test]
    #[cfg(unix)]
    fn a_mismatch_stops_before_timing() {
        let dir = tempfile::tempdir().unwrap();
        let (x, ours) = (vec![0.0; 15 * 12], vec![0.0; 15 * 9]);
        let bad = fake_python(dir.path(), 4, r#"{"version": "fake", "mismatch": 0.25}"#);
        let e = ort_offline(&bad, b"m", &x, &ours, 1, (0.0, 1), OrtLevel::All, 1e-4).unwrap_err();
        assert!(matches!(e, EvalError::Check(_)), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains("2.500e-1") && msg.contains("nothing was timed"),
            "{msg}"
        );
        let nan = fake_python(dir.path(), 4, r#"{"version": "fake", "mismatch": "nan"}"#);
        let e = ort_offline(&nan, b"m", &x, &ours, 1, (0.0, 1), OrtLevel::All, 1e-4).unwrap_err();
        assert!(e.to_string().contains("\"nan\""), "{e}");
        let good = fake_python(
            dir.path(),
            0,
            r#"{"runs": 2, "seconds": 0.5, "max_abs_diff": 1e-7, "peak_mb": 10}"#,
        );
        let r = ort_offline(&good, b"m", &x, &ours, 1, (0.0, 1), OrtLevel::All, 1e-4).unwrap();
        assert_eq!((r.runs, r.frames_per_s), (2, 4.0));
        // Another failure of the child is not a mismatch: the bench notes it and goes on.
        let crash = fake_python(dir.path(), 1, "Traceback");
        let e = ort_offline(&crash, b"m", &x, &ours, 1, (0.0, 1), OrtLevel::All, 1e-4).unwrap_err();
        assert!(!matches!(e, EvalError::Check(_)), "{e}");
    }

    #[test]
    fn last_lines_and_levels() {
        let cases = [("a\nb\n\n", "b"), ("", ""), ("  x  \n \n", "x")];
        for (text, want) in cases {
            assert_eq!(last_line(text), want, "{text:?}");
        }
        assert_eq!(OrtLevel::All.name(), "all");
        assert_eq!(OrtLevel::Disabled.name(), "disabled");
        // The script knows both level names.
        assert!(ORT_SCRIPT.contains("\"disabled\": ort.GraphOptimizationLevel.ORT_DISABLE_ALL"));
    }
}
