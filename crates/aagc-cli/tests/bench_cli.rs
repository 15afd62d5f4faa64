//! End-to-end test of `aagc bench --quick --json F`: exit status, every expected row in the
//! JSON and the table, positive finite figures, nothing written but F. No timing assertions
//! (the machine is shared; the figures are not checked against any value).

use std::path::Path;
use std::process::Command;

use serde_json::Value;

/// onnxruntime and our runtime run the same bytes on the same input: their outputs agree to
/// this (f32; the export tests hold them to 1e-5).
const ORT_AGREE_TOL: f64 = 1e-4;
/// The 1-thread training row is its own baseline: speed-up 1 up to rounding.
const SPEEDUP_TOL: f64 = 1e-12;

/// `v[key]` as a positive finite number, else a panic naming the row.
fn positive(v: &Value, key: &str, row: &str) -> f64 {
    let x = v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{row}: `{key}` is not a number: {v}"));
    assert!(x.is_finite() && x > 0.0, "{row}: `{key}` = {x}");
    x
}

/// The row of `rows` whose fields equal `keys`.
fn find<'a>(rows: &'a Value, keys: &[(&str, Value)]) -> &'a Value {
    rows.as_array()
        .expect("an array of rows")
        .iter()
        .find(|r| keys.iter().all(|(k, v)| r[*k] == *v))
        .unwrap_or_else(|| panic!("no row with {keys:?} in {rows}"))
}

#[test]
fn bench_quick_json_has_every_row() {
    let dir = tempfile::tempdir().unwrap();
    // The working directory is a fresh folder (so that we see what the command writes); the
    // project's ./.venv, when there is one, is linked in so that onnxruntime is found as it
    // would be from the repository root.
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv");
    if venv.is_dir() {
        std::os::unix::fs::symlink(&venv, dir.path().join(".venv")).unwrap();
    }
    let json_path = dir.path().join("bench.json");
    let out = Command::new(env!("CARGO_BIN_EXE_aagc"))
        .args(["bench", "--quick", "--threads", "2", "--json"])
        .arg(&json_path)
        .current_dir(dir.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");

    // Nothing but the JSON (and the link made above) in the working directory.
    let mut entries: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    entries.sort();
    let mut want = vec!["bench.json".to_string()];
    if venv.is_dir() {
        want.insert(0, ".venv".to_string());
    }
    assert_eq!(entries, want);

    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    assert_eq!(v["quick"], Value::Bool(true));
    assert!(
        v["machine"]["cores"].as_u64().is_some_and(|c| c >= 1),
        "{v}"
    );
    assert_eq!(v["threads"]["training"], serde_json::json!([1, 2]));

    // The FMA ceiling heads the offline rows; measured wherever the CPU has AVX2 + FMA.
    let r = find(&v["offline"], &[("kind", "fma_peak".into())]);
    #[cfg(target_arch = "x86_64")]
    let avx2_fma =
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    let avx2_fma = false;
    assert_eq!(r["available"], Value::Bool(avx2_fma), "{r}");
    if avx2_fma {
        positive(r, "gflop_per_s", "offline FMA peak");
    }

    for model in ["small", "paper"] {
        for (l, threads) in [(0, 1), (5, 1), (5, 2)] {
            let row = format!("streaming {model} L={l}, {threads} thread(s)");
            let r = find(
                &v["streaming"],
                &[
                    ("model", model.into()),
                    ("lookahead", l.into()),
                    ("threads", threads.into()),
                ],
            );
            for key in [
                "mean_ms",
                "p50_ms",
                "p99_ms",
                "frames_per_s",
                "budget_ratio",
            ] {
                positive(r, key, &row);
            }
            assert!(
                positive(r, "p50_ms", &row) <= positive(r, "p99_ms", &row),
                "{r}"
            );
            assert!(r["frames"].as_u64().is_some_and(|n| n >= 1), "{r}");
            positive(r, "peak_mb", &row);
        }

        let row = format!("streaming {model} batched");
        let r = find(
            &v["streaming"],
            &[("model", model.into()), ("batched", true.into())],
        );
        assert_eq!(r["sessions"], serde_json::json!(3), "{r}");
        for key in [
            "batched_round_ms",
            "separate_round_ms",
            "batched_frames_per_s",
            "separate_frames_per_s",
            "batched_vs_separate",
            "peak_mb",
        ] {
            positive(r, key, &row);
        }

        let row = format!("offline {model}");
        let r = find(
            &v["offline"],
            &[("model", model.into()), ("threads", 1.into())],
        );
        for key in ["mean_ms", "frames_per_s", "gflop_per_s", "peak_mb"] {
            positive(r, key, &row);
        }
        if v["onnxruntime"]["found"] == Value::Bool(true) {
            let o = &r["onnxruntime"];
            positive(o, "frames_per_s", &row);
            positive(r, "ratio_onnxruntime", &row);
            let diff = o["max_abs_diff"].as_f64().expect("max_abs_diff");
            assert!(diff <= ORT_AGREE_TOL, "{row}: ours vs onnxruntime {diff}");
        } else {
            let note = r["onnxruntime_note"].as_str().unwrap_or_default();
            assert!(
                note.starts_with("onnxruntime: not installed (searched"),
                "{row}: {r}"
            );
            assert!(stdout.contains(note), "{stdout}");
        }

        let row = format!("offline {model} 2 threads");
        let r = find(
            &v["offline"],
            &[("model", model.into()), ("threads", 2.into())],
        );
        for key in [
            "mean_ms",
            "frames_per_s",
            "gflop_per_s",
            "speedup_vs_1_thread",
            "peak_mb",
        ] {
            positive(r, key, &row);
        }
        assert_eq!(r["bitwise_equal_1_thread"], Value::Bool(true), "{row}: {r}");

        // The bf16 rows: offline against f32 (compared before timing) and streamed at L = 5.
        let row = format!("bf16 offline {model}");
        let r = find(
            &v["bf16"],
            &[("model", model.into()), ("kind", "offline".into())],
        );
        for key in [
            "mean_ms",
            "frames_per_s",
            "gflop_per_s",
            "ratio_f32",
            "max_abs_diff_f32",
            "max_deg_f32",
            "peak_mb",
        ] {
            positive(r, key, &row);
        }
        for threads in [1, 2] {
            let row = format!("bf16 streaming {model} {threads} thread(s)");
            let r = find(
                &v["bf16"],
                &[
                    ("model", model.into()),
                    ("kind", "streaming".into()),
                    ("threads", threads.into()),
                ],
            );
            for key in ["mean_ms", "p99_ms", "ratio_f32_time", "peak_mb"] {
                positive(r, key, &row);
            }
        }

        let row = format!("training {model} reference");
        let r = find(
            &v["training"],
            &[("model", model.into()), ("kind", "reference".into())],
        );
        for key in [
            "mean_ms",
            "frames_per_s",
            "peak_mb",
            "fast_same_batch_frames_per_s",
            "fast_same_batch_x",
        ] {
            positive(r, key, &row);
        }
        for threads in [1, 2] {
            let row = format!("training {model} {threads} thread(s)");
            let r = find(
                &v["training"],
                &[
                    ("model", model.into()),
                    ("kind", "fast".into()),
                    ("threads", threads.into()),
                ],
            );
            for key in ["mean_ms", "frames_per_s", "speedup_vs_1_thread", "peak_mb"] {
                positive(r, key, &row);
            }
            if threads == 1 {
                let s = positive(r, "speedup_vs_1_thread", &row);
                assert!((s - 1.0).abs() <= SPEEDUP_TOL, "{row}: {s}");
            }
        }
        // The PyTorch row: measured when a Python with torch was found (compared before
        // timing), else reported as skipped (CI has no torch: docs/decisions.md).
        let row = format!("training {model} vs PyTorch");
        let r = find(
            &v["training"],
            &[("model", model.into()), ("kind", "pytorch".into())],
        );
        if v["pytorch"]["found"] == Value::Bool(true) {
            for key in ["mean_ms", "frames_per_s", "torch_frames_per_s", "x_torch"] {
                positive(r, key, &row);
            }
            assert!(
                r["worst_rel_diff"].as_f64().is_some_and(|d| d <= 1e-3),
                "{row}: {r}"
            );
        } else {
            assert_eq!(r["skipped"], "PyTorch not found", "{row}: {r}");
            assert!(v["pytorch"]["searched"].is_array(), "{v}");
        }
    }
    for phase in ["load", "streaming", "offline", "bf16", "training"] {
        let r = find(&v["memory"], &[("phase", phase.into())]);
        positive(r, "peak_mb", &format!("memory {phase}"));
    }

    // The table: a header with the machine facts, the column titles, then one line per row
    // (8 streaming: 3 per model and a batched one; 4 offline: 1 and 2 threads; 6 bf16: per
    // model offline and streaming on 1 and 2 threads; 8 training: per model reference, 1 and
    // 2 threads, PyTorch; 5 memory), in phase order.
    let lines: Vec<&str> = stdout.lines().collect();
    assert!(
        lines[0].contains("core(s)") && lines[0].contains("thread"),
        "{stdout}"
    );
    assert!(lines[1].starts_with("phase"), "{stdout}");
    let phases: Vec<&str> = lines[2..]
        .iter()
        .map(|l| l.split_whitespace().next().unwrap_or(""))
        .collect();
    let mut expected = vec!["streaming"; 8];
    expected.extend(["offline"; 5]);
    expected.extend(["bf16"; 6]);
    expected.extend(["training"; 8]);
    expected.extend(["memory"; 5]);
    assert_eq!(phases, expected, "{stdout}");
    // One progress line per item on stderr.
    assert!(
        stderr.lines().filter(|l| l.starts_with("bench [")).count() >= 15,
        "{stderr}"
    );
}
