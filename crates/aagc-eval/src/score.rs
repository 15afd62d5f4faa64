//! Scores: the paper's Table 1 columns and the TransPose/PIP form, per sequence and summarised
//! over a dataset.
//!
//! Per DESIGN.md "Metrics": each metric is averaged over a sequence's frames
//! ([`aagc_body::metrics`]), then mean ± (population) std over the dataset's sequences
//! ([`Summary`]). Predictions are projected onto SO(3) before scoring ([`crate::predict`]).

use aagc_body::graph::NUM_NODES;
use aagc_body::metrics::{
    MeanStd, PaperMetrics, TransPoseMetrics, paper_errors, pose_from_nodes, transpose_metrics,
};
use aagc_body::normalize::output_rotations;
use aagc_body::{Mat3, Skeleton};
use serde_json::{Value, json};

/// Frame rate of prepared sequences (the jerk's time step), Hz.
pub const FPS: f64 = 60.0;

/// The scores of one sequence.
#[derive(Clone, Debug)]
pub struct SeqScores {
    /// Sequence name.
    pub name: String,
    /// Frames.
    pub frames: usize,
    /// The paper's metrics (frame means).
    pub paper: PaperMetrics,
    /// The TransPose/PIP form.
    pub transpose: TransPoseMetrics,
    /// Frames per second of the prediction (wall clock; 0 when not timed).
    pub frames_per_s: f64,
}

impl SeqScores {
    /// As JSON (`aagc eval --json FILE`'s per-sequence object; units in the keys).
    pub fn to_json(&self) -> Value {
        json!({
            "name": self.name,
            "frames": self.frames,
            "dip_err_deg": self.paper.dip_err_deg,
            "ang_err_deg": self.paper.ang_err_deg,
            "pos_err_cm": self.paper.pos_err_cm,
            "jerk_err_km_s3": self.paper.jerk_err_km_s3,
            "sip_err_deg": self.transpose.sip_err_deg,
            "ang_err_24_deg": self.transpose.ang_err_deg,
            "pos_err_24_cm": self.transpose.pos_err_cm,
            "jitter_100m_s3": self.transpose.jitter_100m_s3,
            "jitter_km_s3": self.transpose.jitter_km_s3,
        })
    }
}

/// Scores projected predictions `pred [T, 15, 9]` against the truth `truth [T, 15, 9]` (both
/// pelvis-relative node rotations, row-major; 60 Hz) on `skeleton`.
///
/// # Panics
/// If the two have different lengths.
pub fn score(name: &str, pred: &[f32], truth: &[f32], skeleton: &Skeleton) -> SeqScores {
    let (p, t) = (
        output_rotations(pred, false),
        output_rotations(truth, false),
    );
    let paper = paper_errors(&p, &t, skeleton, FPS).means();
    let poses = |r: &[[Mat3; NUM_NODES]]| r.iter().map(pose_from_nodes).collect::<Vec<_>>();
    let transpose = transpose_metrics(&poses(&p), &poses(&t), skeleton, FPS);
    SeqScores {
        name: name.to_string(),
        frames: p.len(),
        paper,
        transpose,
        frames_per_s: 0.0,
    }
}

/// Mean ± std over sequences of every column.
#[derive(Clone, Copy, Debug)]
pub struct Summary {
    /// DIP Err, degrees.
    pub dip: MeanStd,
    /// Ang Err (15 nodes), degrees.
    pub ang: MeanStd,
    /// Pos Err (15 joints), cm.
    pub pos: MeanStd,
    /// Jerk Err, km/s³.
    pub jerk: MeanStd,
    /// SIP Err, degrees.
    pub sip: MeanStd,
    /// Angle over 24 joints, degrees.
    pub ang24: MeanStd,
    /// Position over 24 joints, cm.
    pub pos24: MeanStd,
    /// Jitter of the prediction, 100 m/s³ (TransPose's unit).
    pub jitter_100: MeanStd,
    /// Jitter of the prediction, km/s³ (PIP's unit).
    pub jitter_km: MeanStd,
}

impl Summary {
    /// Of a dataset's sequence scores (NaN columns when empty).
    pub fn of(scores: &[SeqScores]) -> Summary {
        let m = |f: fn(&SeqScores) -> f64| MeanStd::of(scores.iter().map(f));
        Summary {
            dip: m(|s| s.paper.dip_err_deg),
            ang: m(|s| s.paper.ang_err_deg),
            pos: m(|s| s.paper.pos_err_cm),
            jerk: m(|s| s.paper.jerk_err_km_s3),
            sip: m(|s| s.transpose.sip_err_deg),
            ang24: m(|s| s.transpose.ang_err_deg),
            pos24: m(|s| s.transpose.pos_err_cm),
            jitter_100: m(|s| s.transpose.jitter_100m_s3),
            jitter_km: m(|s| s.transpose.jitter_km_s3),
        }
    }

    /// As JSON: `{column: {mean, std}}` with the units in the keys.
    pub fn to_json(self) -> Value {
        let ms = |v: MeanStd| json!({ "mean": v.mean, "std": v.std });
        json!({
            "dip_err_deg": ms(self.dip),
            "ang_err_deg": ms(self.ang),
            "pos_err_cm": ms(self.pos),
            "jerk_err_km_s3": ms(self.jerk),
            "transpose": {
                "sip_err_deg": ms(self.sip),
                "ang_err_24_deg": ms(self.ang24),
                "pos_err_24_cm": ms(self.pos24),
                "jitter_100m_s3": ms(self.jitter_100),
                "jitter_km_s3": ms(self.jitter_km),
            }
        })
    }
}

/// `12.34 ± 1.23` (`-` for NaN, e.g. no sequences).
pub fn pm(v: MeanStd) -> String {
    if v.mean.is_nan() {
        "-".to_string()
    } else {
        format!("{:.2} ± {:.2}", v.mean, v.std)
    }
}

/// The two tables, paper form then TransPose/PIP form, one row per `(label, scores)`, each
/// cell mean ± std over the row's sequences ([`Summary`]); lines end with `\n`.
pub fn format_tables(rows: &[(String, Vec<SeqScores>)]) -> String {
    let w = rows
        .iter()
        .map(|r| r.0.chars().count())
        .max()
        .unwrap_or(8)
        .max(8);
    let mut s = format!(
        "{:<w$} {:>4} {:>15} {:>15} {:>15} {:>15}\n",
        "", "seqs", "DIP Err (°)", "Ang Err (°)", "Pos Err (cm)", "Jerk Err (km/s³)"
    );
    for (label, scores) in rows {
        let m = Summary::of(scores);
        s += &format!(
            "{label:<w$} {:>4} {:>15} {:>15} {:>15} {:>15}\n",
            scores.len(),
            pm(m.dip),
            pm(m.ang),
            pm(m.pos),
            pm(m.jerk)
        );
    }
    s += "\n";
    s += "TransPose/PIP form (24 joints, non-node joints identity local in both; jitter of the \
          prediction, TransPose reports 100 m/s³, PIP km/s³):\n";
    s += &format!(
        "{:<w$} {:>4} {:>15} {:>15} {:>15} {:>17} {:>15}\n",
        "",
        "seqs",
        "SIP Err (°)",
        "Ang Err (°)",
        "Pos Err (cm)",
        "Jitter (100m/s³)",
        "Jitter (km/s³)"
    );
    for (label, scores) in rows {
        let m = Summary::of(scores);
        s += &format!(
            "{label:<w$} {:>4} {:>15} {:>15} {:>15} {:>17} {:>15}\n",
            scores.len(),
            pm(m.sip),
            pm(m.ang24),
            pm(m.pos24),
            pm(m.jitter_100),
            pm(m.jitter_km)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::Body;
    use aagc_body::graph::DIP_NODES;
    use aagc_body::normalize::OUTPUT_FEATURES;
    use aagc_body::rotation::{Axis, axis_rotation};

    /// Angles from f64 rotations stored as f32 and read back, degrees.
    const ANGLE_TOL_DEG: f64 = 1e-3;

    /// `[T, 15, 9]` of the given node rotations, every frame the same.
    fn flat(frames: usize, nodes: &[Mat3; NUM_NODES]) -> Vec<f32> {
        let mut v = Vec::with_capacity(frames * NUM_NODES * OUTPUT_FEATURES);
        for _ in 0..frames {
            for r in nodes {
                for i in 0..3 {
                    for j in 0..3 {
                        v.push(r[(i, j)] as f32);
                    }
                }
            }
        }
        v
    }

    /// One node of the prediction rotated by a known angle: Ang Err = θ / 15, DIP Err = θ / 4
    /// for a DIP node (hips, shoulders) else 0; SIP Err = θ / 4 for a SIP joint; the 24-joint
    /// angle counts the node's joint and the non-node joints below it that follow it.
    #[test]
    fn a_node_rotated_by_a_known_angle() {
        let skeleton = Skeleton::smpl(Body::Neutral);
        let theta = 30.0f64;
        // (node, SIP Err, 24-joint angle), each in units of θ.
        let cases = [
            (0, 0.25, 1.0 / 24.0),  // L_Hip (joint 1): a SIP joint, child is a node
            (11, 0.25, 1.0 / 24.0), // L_Shoulder (16)
            (13, 0.0, 3.0 / 24.0),  // L_Elbow (18): wrist 20 and hand 22 follow it
            (3, 0.0, 3.0 / 24.0),   // L_Knee (4): ankle 7 and foot 10 follow it
            (7, 0.0, 1.0 / 24.0),   // Neck (12): its child Head is a node
        ];
        let truth = flat(6, &[Mat3::identity(); NUM_NODES]);
        for (node, sip, ang24) in cases {
            let mut nodes = [Mat3::identity(); NUM_NODES];
            nodes[node] = axis_rotation(Axis::X, theta.to_radians());
            let s = score("case", &flat(6, &nodes), &truth, &skeleton);
            let dip = if DIP_NODES.contains(&node) { 0.25 } else { 0.0 };
            let want = [
                ("Ang Err", s.paper.ang_err_deg, theta / 15.0),
                ("DIP Err", s.paper.dip_err_deg, theta * dip),
                ("SIP Err", s.transpose.sip_err_deg, theta * sip),
                ("Ang Err 24", s.transpose.ang_err_deg, theta * ang24),
            ];
            for (what, got, want) in want {
                assert!(
                    (got - want).abs() < ANGLE_TOL_DEG,
                    "node {node}: {what} {got} ≠ {want}"
                );
            }
            assert_eq!(s.frames, 6);
            assert!(s.paper.pos_err_cm >= 0.0);
            assert!(
                s.paper.jerk_err_km_s3.abs() < 1e-6,
                "constant error, no jerk"
            );
        }
        // The same sequence: every error is zero.
        let s = score("same", &truth, &truth, &skeleton);
        assert_eq!((s.paper.ang_err_deg, s.paper.pos_err_cm), (0.0, 0.0));
    }

    #[test]
    fn summary_is_mean_and_population_std() {
        let skeleton = Skeleton::smpl(Body::Neutral);
        let truth = flat(4, &[Mat3::identity(); NUM_NODES]);
        // Rotating all 15 nodes by θ gives Ang Err θ: sequences at 10° and 20° → 15 ± 5.
        let seqs: Vec<SeqScores> = [10.0f64, 20.0]
            .iter()
            .map(|deg| {
                let r = axis_rotation(Axis::Z, deg.to_radians());
                score("s", &flat(4, &[r; NUM_NODES]), &truth, &skeleton)
            })
            .collect();
        let m = Summary::of(&seqs);
        assert!((m.ang.mean - 15.0).abs() < ANGLE_TOL_DEG, "{:?}", m.ang);
        assert!((m.ang.std - 5.0).abs() < ANGLE_TOL_DEG, "{:?}", m.ang);
        assert!((m.dip.mean - 15.0).abs() < ANGLE_TOL_DEG, "{:?}", m.dip);
        let j = m.to_json();
        assert!((j["ang_err_deg"]["mean"].as_f64().unwrap() - 15.0).abs() < ANGLE_TOL_DEG);
        assert!(j["transpose"]["sip_err_deg"]["std"].is_number(), "{j}");
        assert!(Summary::of(&[]).ang.mean.is_nan());
    }

    #[test]
    fn plus_minus_and_tables() {
        let cases = [
            (
                MeanStd {
                    mean: 12.345,
                    std: 1.0,
                },
                "12.35 ± 1.00",
            ),
            (
                MeanStd {
                    mean: 0.0,
                    std: 0.0,
                },
                "0.00 ± 0.00",
            ),
            (
                MeanStd {
                    mean: f64::NAN,
                    std: f64::NAN,
                },
                "-",
            ),
        ];
        for (v, want) in cases {
            assert_eq!(pm(v), want);
        }
        let skeleton = Skeleton::smpl(Body::Neutral);
        let truth = flat(4, &[Mat3::identity(); NUM_NODES]);
        let rows = vec![
            ("a".to_string(), vec![score("s", &truth, &truth, &skeleton)]),
            ("empty".to_string(), vec![]),
        ];
        let t = format_tables(&rows);
        let lines: Vec<&str> = t.lines().collect();
        // Title, 2 rows, blank, caption, title, 2 rows.
        assert_eq!(lines.len(), 8, "{t}");
        assert!(
            lines[0].contains("DIP Err (°)") && lines[5].contains("SIP Err (°)"),
            "{t}"
        );
        assert!(
            lines[1].starts_with("a ") && lines[1].contains("0.00 ± 0.00"),
            "{t}"
        );
        assert!(
            lines[2].starts_with("empty") && lines[2].ends_with(" -"),
            "{t}"
        );
    }
}
