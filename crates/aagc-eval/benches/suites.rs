//! `cargo bench -p aagc-eval`: the `aagc bench` suites on the same harness
//! ([`aagc_eval::bench`]) plus the finer-grained rows — offline with the function kernel and
//! onnxruntime without graph optimisation, training with both mixing kernels and the inference
//! forward alone — for `small` and `paper`, streaming at L = 0 and 5, training on 1 and 2
//! threads. One table on stdout, progress on stderr; a few minutes in the bench profile.
//!
//! Run: `cargo bench -p aagc-eval` (add `-- --quick` for a smoke run of a few seconds; run
//! without cargo's `--bench` flag, e.g. by `cargo test --benches`, it is always quick).

use aagc_eval::bench::{BenchOptions, run};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let has = |flag: &str| args.iter().any(|a| a == flag);
    let options = BenchOptions {
        quick: has("--quick") || !has("--bench"),
        threads: Some(2),
        models: Vec::new(),
        detail: true,
        title: "aagc-eval bench".to_string(),
    };
    match run(&options, &mut |item| eprintln!("{item}")) {
        Ok(report) => print!("{}", report.table),
        Err(e) => {
            let mut msg = e.to_string();
            let mut source = std::error::Error::source(&e);
            while let Some(s) = source {
                msg += &format!(": {s}");
                source = s.source();
            }
            eprintln!("error: {msg}");
            std::process::exit(1);
        }
    }
}
