//! The bench table: one row per measurement, aligned columns, ratios as `0.94×`.

/// One row of the table.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// `streaming`, `offline`, `training` or `memory`.
    pub phase: &'static str,
    /// The model (preset or file stem; `-` for memory rows).
    pub model: String,
    /// What was measured (sizes, kernel, threads).
    pub setting: String,
    /// Mean wall time per run, ms.
    pub mean_ms: Option<f64>,
    /// Median, ms.
    pub p50_ms: Option<f64>,
    /// 99th percentile, ms.
    pub p99_ms: Option<f64>,
    /// Throughput, frames per second.
    pub frames_per_s: Option<f64>,
    /// Peak resident set during the row, MB.
    pub peak_mb: Option<f64>,
    /// Ratios and remarks (the last column).
    pub note: String,
}

impl Row {
    /// A row with the given phase, model and setting and no figures yet.
    pub fn new(phase: &'static str, model: &str, setting: String) -> Row {
        Row {
            phase,
            model: model.to_string(),
            setting,
            mean_ms: None,
            p50_ms: None,
            p99_ms: None,
            frames_per_s: None,
            peak_mb: None,
            note: String::new(),
        }
    }

    /// The row with its mean wall time per run (ms), throughput and peak memory (MB) set.
    pub fn with_rate(mut self, mean_ms: f64, frames_per_s: f64, peak_mb: f64) -> Row {
        self.mean_ms = Some(mean_ms);
        self.frames_per_s = Some(frames_per_s);
        self.peak_mb = Some(peak_mb);
        self
    }
}

fn fmt_opt(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:.decimals$}"),
        _ => "-".to_string(),
    }
}

/// The table: a header line, the column titles and one line per row (`-` for a missing or
/// non-finite figure).
pub fn format_table(header: &str, rows: &[Row]) -> String {
    let mw = rows.iter().map(|r| r.model.len()).max().unwrap_or(5).max(5);
    let sw = rows
        .iter()
        .map(|r| r.setting.len())
        .max()
        .unwrap_or(7)
        .max(7);
    let mut s = format!("{header}\n");
    s += &format!(
        "{:<9} {:<mw$} {:<sw$} {:>9} {:>9} {:>9} {:>10} {:>8}  {}\n",
        "phase", "model", "setting", "mean ms", "p50 ms", "p99 ms", "frames/s", "peak MB", "ratio"
    );
    for r in rows {
        s += &format!(
            "{:<9} {:<mw$} {:<sw$} {:>9} {:>9} {:>9} {:>10} {:>8}  {}\n",
            r.phase,
            r.model,
            r.setting,
            fmt_opt(r.mean_ms, 3),
            fmt_opt(r.p50_ms, 3),
            fmt_opt(r.p99_ms, 3),
            fmt_opt(
                r.frames_per_s,
                if r.frames_per_s < Some(10.0) { 2 } else { 1 }
            ),
            fmt_opt(r.peak_mb, 0),
            r.note
        );
    }
    s
}

/// A ratio as `0.94×`: two significant digits below 1 (`0.048×`, `0.0079×`), two decimals
/// up to 10, one above; `-` for a negative or non-finite ratio.
pub fn ratio_x(r: f64) -> String {
    if !r.is_finite() || r < 0.0 {
        "-".to_string()
    } else if r >= 10.0 {
        format!("{r:.1}×")
    } else if r >= 1.0 || r == 0.0 {
        format!("{r:.2}×")
    } else {
        let decimals = (1 - r.log10().floor() as i32).clamp(2, 8) as usize;
        format!("{r:.decimals$}×")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ratios() {
        let cases = [
            (0.0123, "0.012×"),
            (0.048, "0.048×"),
            (0.00794, "0.0079×"),
            (0.1, "0.10×"),
            (0.94, "0.94×"),
            (1.0, "1.00×"),
            (24.94, "24.9×"),
            (f64::NAN, "-"),
            (-1.0, "-"),
        ];
        for (r, want) in cases {
            assert_eq!(ratio_x(r), want, "{r}");
        }
    }

    #[test]
    fn table_has_one_line_per_row() {
        let row = |phase, note: &str| Row {
            phase,
            model: "small".into(),
            setting: "L=0".into(),
            mean_ms: Some(0.1),
            p50_ms: None,
            p99_ms: Some(f64::NAN),
            frames_per_s: Some(10000.0),
            peak_mb: Some(100.0),
            note: note.into(),
        };
        let t = format_table("header", &[row("streaming", "a"), row("offline", "b")]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 4, "{t}");
        assert!(
            lines[2].starts_with("streaming") && lines[2].ends_with("  a"),
            "{t}"
        );
        assert!(
            lines[3].contains("10000.0") && lines[3].contains(" - "),
            "{t}"
        );
        // Below 10 frames/s: two decimals.
        let mut slow = row("training", "c");
        slow.frames_per_s = Some(1.18);
        assert!(format_table("h", &[slow]).contains(" 1.18 "));
    }
}
