//! Helpers shared by the CLI test files: run `aagc`, and check its outcome.
#![allow(dead_code)] // each test file uses its own subset

use std::path::Path;
use std::process::{Command, Output};

/// Runs the `aagc` binary under test with `args`.
pub fn aagc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aagc"))
        .args(args)
        .output()
        .unwrap()
}

/// Asserts success (showing stdout and stderr otherwise); returns stdout.
pub fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Asserts failure (showing stdout otherwise); returns stderr.
pub fn fails(o: &Output) -> String {
    assert!(
        !o.status.success(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}
