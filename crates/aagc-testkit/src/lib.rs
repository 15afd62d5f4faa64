//! Test helpers shared by libaagc's crates.
//!
//! - [`shared_data`]: the real data in `../shared/data` beside the checkout. Without it a test
//!   prints `skipped: …` and returns early, except when the environment variable `CI` is set
//!   (as `.ci/run` sets it): then the test **fails** with its name, so that CI can never pass
//!   by skipping.
//! - [`max_rel`], [`max_abs`]: the error measures the numeric tests compare against their
//!   named tolerances.
//!
//! Std only: every crate of the workspace can take it as a dev-dependency.

use std::path::PathBuf;

/// The workspace root (this crate sits in `crates/aagc-testkit`).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// Whether the `CI` environment variable is set to something other than empty, `0` or
/// `false` (the convention of CI services; `.ci/run` exports `CI=1`).
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !matches!(v.trim(), "" | "0" | "false" | "FALSE"))
}

/// `../shared/data` beside the workspace (its `SOURCES.md` describes it), if present.
///
/// Without it: under [`in_ci`] this **panics** naming the calling test (a test that needs the
/// shared data must not pass by skipping in CI); otherwise it prints
/// `skipped: <test>: <path> not found` and returns `None`, and the test returns early.
#[track_caller]
pub fn shared_data() -> Option<PathBuf> {
    let p = workspace_root().join("../shared/data");
    if p.is_dir() {
        return Some(p);
    }
    missing(&p)
}

/// A file or folder inside [`shared_data`] (e.g. `"corpus/cmu"`), with the same rule when it is
/// missing.
#[track_caller]
pub fn shared_path(rel: &str) -> Option<PathBuf> {
    let p = shared_data()?.join(rel);
    if p.exists() {
        return Some(p);
    }
    missing(&p)
}

#[track_caller]
fn missing(p: &std::path::Path) -> Option<PathBuf> {
    let thread = std::thread::current();
    let test = thread.name().unwrap_or("a test");
    if in_ci() {
        panic!(
            "{test}: {} not found, and CI is set: tests that need the shared data fail in CI \
             instead of skipping (put ../shared beside the checkout)",
            p.display()
        );
    }
    eprintln!("skipped: {test}: {} not found", p.display());
    None
}

/// `max |a − b| / max |b|`: the largest absolute difference relative to the reference `b`'s
/// largest magnitude (the plain difference when `b` is all zero).
///
/// # Panics
/// If the lengths differ.
#[track_caller]
pub fn max_rel<A: Copy + Into<f64>, B: Copy + Into<f64>>(a: &[A], b: &[B]) -> f64 {
    let err = max_abs(a, b);
    let scale = b.iter().fold(0.0_f64, |m, v| m.max((*v).into().abs()));
    if scale == 0.0 { err } else { err / scale }
}

/// `max |a − b|` over the entries; a NaN difference counts as infinity, so that a `< tol`
/// assertion fails on it.
///
/// # Panics
/// If the lengths differ.
#[track_caller]
pub fn max_abs<A: Copy + Into<f64>, B: Copy + Into<f64>>(a: &[A], b: &[B]) -> f64 {
    assert_eq!(a.len(), b.len(), "compared slices differ in length");
    a.iter().zip(b).fold(0.0_f64, |m, (x, y)| {
        let d = ((*x).into() - (*y).into()).abs();
        if d.is_nan() { f64::INFINITY } else { m.max(d) }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measures() {
        assert_eq!(max_abs(&[1.0_f32, 2.0], &[1.5_f64, 2.0]), 0.5);
        assert_eq!(max_rel(&[1.0_f64, 2.0], &[1.0_f64, 4.0]), 0.5);
        assert_eq!(max_rel(&[0.5_f64], &[0.0_f64]), 0.5);
        assert_eq!(max_abs(&[f32::NAN], &[0.0_f32]), f64::INFINITY);
        assert!(max_rel(&[f64::NAN, 1.0], &[1.0, 1.0]) > 1e300);
    }

    #[test]
    #[should_panic(expected = "differ in length")]
    fn lengths_must_match() {
        max_abs(&[1.0_f64], &[1.0_f64, 2.0]);
    }

    #[test]
    fn ci_flag() {
        // Only reads the variable; the test does not change the environment (tests run in
        // parallel threads).
        let v = std::env::var("CI").ok();
        let want = v.is_some_and(|v| !matches!(v.trim(), "" | "0" | "false" | "FALSE"));
        assert_eq!(in_ci(), want);
    }
}
