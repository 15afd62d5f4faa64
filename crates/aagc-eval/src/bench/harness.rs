//! The timing harness: timed repeats, percentiles, and what `/proc` says about this process
//! and the machine (peak resident set, CPU model, load average).

use std::time::Instant;

use crate::error::Result;

/// Per-run wall times of [`repeat_timed`] and the first run's result.
pub struct Timed<T> {
    /// Seconds of each timed run.
    pub times: Vec<f64>,
    /// What the first call returned (the warm-up run's, if there was one).
    pub first: T,
}

impl<T> Timed<T> {
    /// Mean seconds per timed run.
    pub fn mean_s(&self) -> f64 {
        self.times.iter().sum::<f64>() / self.times.len() as f64
    }
}

/// One core's f32 multiply-add ceiling in GFLOP/s: [`aagc_model::packed::fma_chains`]
/// timed like every other row (`quick`: one short call, the figure not meaningful); `None`
/// on a CPU without AVX2 + FMA.
pub fn fma_peak_gflops(quick: bool) -> Result<Option<f64>> {
    use aagc_model::packed::{PEAK_CHAINS, fma_chains};
    let iters = if quick { 1_000 } else { 1_000_000 };
    let (seconds, max_runs) = if quick { (0.0, 1) } else { (0.3, 200) };
    if fma_chains(1).is_none() {
        return Ok(None);
    }
    let t = repeat_timed(true, seconds, max_runs, || {
        Ok(std::hint::black_box(fma_chains(std::hint::black_box(
            iters,
        ))))
    })?;
    let flop = 16.0 * PEAK_CHAINS as f64 * iters as f64;
    Ok(Some(flop / t.mean_s() / 1e9))
}

/// Calls `step` once untimed if `warmup`, then times it repeatedly: at least once, until
/// `seconds` of wall time have passed or `max_runs` runs are done (`max_runs ≥ 1`).
pub fn repeat_timed<T>(
    warmup: bool,
    seconds: f64,
    max_runs: usize,
    mut step: impl FnMut() -> Result<T>,
) -> Result<Timed<T>> {
    let mut first = if warmup { Some(step()?) } else { None };
    let mut times = Vec::new();
    let start = Instant::now();
    while times.is_empty() || (times.len() < max_runs && start.elapsed().as_secs_f64() < seconds) {
        let t = Instant::now();
        let out = step()?;
        times.push(t.elapsed().as_secs_f64());
        if first.is_none() {
            first = Some(out);
        }
    }
    let first = first.expect("at least one run");
    Ok(Timed { times, first })
}

/// Nearest-rank percentile `q ∈ [0, 1]` of ascending `sorted` (the smallest value with at least
/// `q · n` values ≤ it); NaN when empty.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// A memory field (`VmHWM`, `VmRSS`, …) of a `/proc/<pid>/status` text, MB (2^20 bytes).
pub fn status_field_mb(status: &str, field: &str) -> Option<f64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map(|kb| kb / 1024.0)
}

/// This process's peak resident set (VmHWM), MB; NaN where `/proc` is not available.
pub fn peak_mb() -> f64 {
    self_status_mb("VmHWM")
}

/// This process's resident set now (VmRSS), MB; NaN where `/proc` is not available.
pub fn rss_mb() -> f64 {
    self_status_mb("VmRSS")
}

fn self_status_mb(field: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| status_field_mb(&s, field))
        .unwrap_or(f64::NAN)
}

/// Resets VmHWM to the current resident set (`/proc/self/clear_refs` ← `5`); true if the
/// kernel accepted it.
pub fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// The CPU model name of a `/proc/cpuinfo` text, if any.
pub fn cpuinfo_model(info: &str) -> Option<String> {
    info.lines()
        .find_map(|l| l.strip_prefix("model name")?.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
}

/// This machine's CPU model name (`/proc/cpuinfo`), if any.
pub fn cpu_name() -> Option<String> {
    cpuinfo_model(&std::fs::read_to_string("/proc/cpuinfo").ok()?)
}

/// The 1-minute load average of a `/proc/loadavg` text, if any.
pub fn loadavg_1min(text: &str) -> Option<f64> {
    text.split_whitespace().next()?.parse().ok()
}

/// This machine's 1-minute load average (`/proc/loadavg`), if any.
pub fn load_average() -> Option<f64> {
    loadavg_1min(&std::fs::read_to_string("/proc/loadavg").ok()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        // (values, q, expected): nearest rank = value at index ceil(q n) − 1.
        let cases: [(&[f64], f64, f64); 7] = [
            (&v, 0.5, 50.0),
            (&v, 0.99, 99.0),
            (&v, 1.0, 100.0),
            (&v, 0.0, 1.0),
            (&[7.0], 0.99, 7.0),
            (&[1.0, 2.0, 3.0], 0.5, 2.0),
            (&[1.0, 2.0], 0.5, 1.0),
        ];
        for (values, q, want) in cases {
            assert_eq!(percentile(values, q), want, "q = {q} of {values:?}");
        }
        assert!(percentile(&[], 0.5).is_nan());
    }

    #[test]
    fn proc_fields() {
        let status = "Name:\taagc\nVmHWM:\t  204800 kB\nVmRSS:\t   1024 kB\n";
        let cases = [
            ("VmHWM", Some(200.0)),
            ("VmRSS", Some(1.0)),
            ("VmSwap", None),
            ("Name", None),
        ];
        for (field, want) in cases {
            assert_eq!(status_field_mb(status, field), want, "{field}");
        }
        let cpuinfo = "processor\t: 0\nvendor_id\t: GenuineIntel\nmodel name\t: Intel(R) Xeon(R)\n";
        assert_eq!(cpuinfo_model(cpuinfo).as_deref(), Some("Intel(R) Xeon(R)"));
        assert_eq!(cpuinfo_model("processor\t: 0\n"), None);
        let cases = [
            ("1.13 0.98 0.90 2/345 6789\n", Some(1.13)),
            ("", None),
            ("x 1 2", None),
        ];
        for (text, want) in cases {
            assert_eq!(loadavg_1min(text), want, "{text:?}");
        }
    }

    #[test]
    fn repeat_timed_counts_runs() {
        // (warm-up, seconds, max runs) → calls, timed runs: at least one, at most max_runs.
        let cases = [
            (true, 0.0, 1, 2, 1),
            (false, 0.0, 1, 1, 1),
            (false, 0.0, 5, 1, 1),
            (true, 10.0, 3, 4, 3),
        ];
        for (warm, secs, max, calls, runs) in cases {
            let mut n = 0;
            let t = repeat_timed(warm, secs, max, || {
                n += 1;
                Ok(n)
            })
            .unwrap();
            assert_eq!((n, t.times.len(), t.first), (calls, runs, 1));
            assert!(t.mean_s() >= 0.0);
        }
    }
}
