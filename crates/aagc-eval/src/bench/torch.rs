//! PyTorch beside our trainer: the same network and loss in PyTorch (`tools/torch_reference.py`,
//! embedded as [`TORCH_SCRIPT`]), given the same parameters and batch in a child process, which
//! checks its loss and gradients against ours and then times one training step.
//!
//! Looked up as `$AAGC_TORCH_PYTHON`, then the onnxruntime candidates
//! ([`super::ort::python_candidates`]); the first that imports numpy and torch is used. PyPI's
//! `torch` wheel for Linux is a CUDA build of several GB (the CPU-only wheels are on
//! download.pytorch.org), so it is not in `bindings/python/requirements-test.txt`: CI runs
//! without it and the bench says so in the row.

use std::path::PathBuf;

use aagc_model::Params;
use aagc_train::grad::Gradients;
use serde_json::{Value, json};

use super::ort::{ChildResult, find_python, mismatch_text, python_candidates, run_child};
use crate::error::{EvalError, Result};

/// `tools/torch_reference.py`, run with `python -c`.
pub const TORCH_SCRIPT: &str = include_str!("../../../../tools/torch_reference.py");

/// The Python used for PyTorch.
#[derive(Clone, Debug)]
pub struct Torch {
    /// The program.
    pub python: PathBuf,
    /// `torch.__version__`.
    pub version: String,
}

/// Where PyTorch is looked for: `$AAGC_TORCH_PYTHON`, then [`python_candidates`].
pub fn torch_candidates() -> Vec<(String, Option<PathBuf>)> {
    let env = std::env::var_os("AAGC_TORCH_PYTHON").filter(|v| !v.is_empty());
    let mut v = vec![(
        match &env {
            Some(v) => format!("$AAGC_TORCH_PYTHON={}", v.to_string_lossy()),
            None => "$AAGC_TORCH_PYTHON".to_string(),
        },
        env.map(PathBuf::from),
    )];
    v.extend(python_candidates());
    v
}

/// The first candidate that imports numpy and torch, or what each one said.
pub fn find_torch(
    candidates: &[(String, Option<PathBuf>)],
) -> std::result::Result<Torch, Vec<String>> {
    find_python(candidates, TORCH_SCRIPT).map(|(python, version)| Torch { python, version })
}

/// PyTorch's figures for one training step.
#[derive(Clone, Debug)]
pub struct TorchRow {
    /// Mean seconds of a timed step.
    pub mean_s: f64,
    /// Timed steps.
    pub runs: u64,
    /// Largest relative difference of its loss and gradients from ours (see the script).
    pub worst_rel: f64,
    /// The tensor where it is largest.
    pub worst: String,
    /// The intra-op threads torch ran with.
    pub threads: u64,
    /// The child's peak resident set, MB, when it could read it.
    pub peak_mb: Option<f64>,
}

/// The case the script reads on stdin: a JSON line naming every tensor and its shape, then
/// the f32 values in that order (the parameters, `x`, `y`, then our `loss`, `grad_x` and
/// `grad.<name>`).
fn case_payload(
    params: &Params<f32>,
    x: (&[f32], [usize; 4]),
    y: (&[f32], [usize; 4]),
    ours: &Gradients<f32>,
) -> Vec<u8> {
    let mut tensors: Vec<(String, Vec<usize>, &[f32])> = params
        .tensors()
        .into_iter()
        .map(|(name, t)| (name, t.shape.clone(), &t.data[..]))
        .collect();
    tensors.push(("x".into(), x.1.to_vec(), x.0));
    tensors.push(("y".into(), y.1.to_vec(), y.0));
    let loss = [ours.loss];
    tensors.push(("loss".into(), Vec::new(), &loss));
    tensors.push(("grad_x".into(), x.1.to_vec(), &ours.x));
    for (name, t) in ours.params.tensors() {
        tensors.push((format!("grad.{name}"), t.shape.clone(), &t.data));
    }
    let header: Vec<Value> = tensors.iter().map(|(n, s, _)| json!([n, s])).collect();
    let mut payload = serde_json::to_vec(&json!({ "tensors": header })).expect("JSON");
    payload.push(b'\n');
    for (_, _, data) in &tensors {
        for v in *data {
            payload.extend_from_slice(&v.to_le_bytes());
        }
    }
    payload
}

/// Runs [`TORCH_SCRIPT`] on our parameters, batch `x [B, T, N, F_in]`, `y [B, T, N, F_out]`
/// and our loss and gradients `ours` (no dropout): compared first (an [`EvalError::Check`]
/// when any tensor differs by more than `tol` relative to its largest value, before anything
/// is timed), then one training step timed for at least `seconds` (at least once, at most
/// `max_runs`) on `threads` intra-op threads.
pub fn torch_training(
    torch: &Torch,
    params: &Params<f32>,
    x: (&[f32], [usize; 4]),
    y: (&[f32], [usize; 4]),
    ours: &Gradients<f32>,
    (seconds, max_runs): (f64, usize),
    tol: f64,
    threads: usize,
) -> Result<TorchRow> {
    let fail = |msg: String| EvalError::Peer {
        peer: "PyTorch",
        python: torch.python.clone(),
        msg,
    };
    let args = [
        "bench".to_string(),
        seconds.to_string(),
        max_runs.min(1 << 30).to_string(),
        tol.to_string(),
        threads.to_string(),
    ];
    let payload = case_payload(params, x, y, ours);
    let v = match run_child(&torch.python, TORCH_SCRIPT, &args, payload, &fail)? {
        ChildResult::Done(v) => v,
        ChildResult::Mismatch(v) => {
            return Err(EvalError::Check(format!(
                "PyTorch {} and our trainer give different losses or gradients on the same \
                 parameters and batch: {} differs by {} relative (allowed {tol:.0e}); nothing \
                 was timed",
                torch.version,
                v["worst"].as_str().unwrap_or("?"),
                mismatch_text(&v["mismatch"])
            )));
        }
    };
    let (Some(runs), Some(secs), Some(worst_rel)) = (
        v["runs"].as_u64(),
        v["seconds"].as_f64(),
        v["worst_rel"].as_f64(),
    ) else {
        return Err(fail(format!(
            "printed JSON without runs, seconds or worst_rel: {v}"
        )));
    };
    Ok(TorchRow {
        mean_s: secs / runs.max(1) as f64,
        runs,
        worst_rel,
        worst: v["worst"].as_str().unwrap_or("").to_string(),
        threads: v["threads"].as_u64().unwrap_or(0),
        peak_mb: v["peak_mb"].as_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_case_names_every_tensor_in_order() {
        let config = aagc_model::ModelConfig::with_hidden("k", 3);
        let params = Params::<f32>::init(&config, 1).unwrap();
        let grads = Gradients {
            loss: 0.5,
            params: params.clone(),
            x: vec![1.0; 2 * 15 * 12],
        };
        let (x, y) = (vec![2.0; 2 * 15 * 12], vec![3.0; 2 * 15 * 9]);
        let p = case_payload(&params, (&x, [1, 2, 15, 12]), (&y, [1, 2, 15, 9]), &grads);
        let line = p.iter().position(|&b| b == b'\n').unwrap();
        let header: Value = serde_json::from_slice(&p[..line]).unwrap();
        let names: Vec<&str> = header["tensors"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t[0].as_str().unwrap())
            .collect();
        let n = params.tensors().len();
        assert_eq!(names[0], "inp.A");
        assert_eq!(&names[n..n + 4], ["x", "y", "loss", "grad_x"]);
        assert_eq!(names[n + 4], "grad.inp.A");
        assert_eq!(names.len(), 2 * n + 4);
        let values: usize = header["tensors"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| {
                t[1].as_array()
                    .unwrap()
                    .iter()
                    .map(|d| d.as_u64().unwrap() as usize)
                    .product::<usize>()
            })
            .sum();
        assert_eq!(p.len() - line - 1, 4 * values);
        assert!(TORCH_SCRIPT.contains("def check_golden"));
    }

    /// A stand-in "python" that answers as the script's child does.
    #[cfg(unix)]
    fn fake(dir: &std::path::Path, status: i32, line: &str) -> Torch {
        Torch {
            python: super::super::ort::fake_program(dir, status, line),
            version: "fake".into(),
        }
    }

    #[test]
    #[cfg(unix)]
    fn a_mismatch_stops_before_timing_and_figures_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let config = aagc_model::ModelConfig::with_hidden("k", 2);
        let params = Params::<f32>::init(&config, 1).unwrap();
        let grads = Gradients {
            loss: 0.5,
            params: params.clone(),
            x: vec![0.0; 15 * 12],
        };
        let (x, y) = (vec![0.0; 15 * 12], vec![0.0; 15 * 9]);
        let run = |t: &Torch| {
            torch_training(
                t,
                &params,
                (&x, [1, 1, 15, 12]),
                (&y, [1, 1, 15, 9]),
                &grads,
                (0.0, 1),
                1e-3,
                1,
            )
        };
        let bad = fake(
            dir.path(),
            4,
            r#"{"mismatch": 0.02, "worst": "grad.l1f.W"}"#,
        );
        let e = run(&bad).unwrap_err();
        assert!(matches!(e, EvalError::Check(_)), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains("grad.l1f.W")
                && msg.contains("2.000e-2")
                && msg.contains("nothing was timed"),
            "{msg}"
        );
        let good = fake(
            dir.path(),
            0,
            r#"{"runs": 4, "seconds": 2.0, "worst_rel": 1e-6, "worst": "loss", "threads": 1}"#,
        );
        let r = run(&good).unwrap();
        assert_eq!((r.runs, r.mean_s, r.threads), (4, 0.5, 1));
        let crash = fake(dir.path(), 1, "Traceback");
        let e = run(&crash).unwrap_err();
        assert!(
            matches!(
                e,
                EvalError::Peer {
                    peer: "PyTorch",
                    ..
                }
            ),
            "{e}"
        );
    }
}
