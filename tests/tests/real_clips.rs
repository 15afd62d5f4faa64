//! Acceptance: every real motion file in `../shared/data` prepares, and its virtual IMUs are sane.

use aagc_body::rotation::is_rotation;
use aagc_body::sensors::SENSOR_LABELS;
use aagc_data::prepare::{self, PrepareOptions};
use aagc_tests::shared_data;

/// Orthonormality of sensor orientations (the 1e-5).
const ORTHONORMAL_TOL: f64 = 1e-5;
/// Plausible per-clip acceleration RMS of a body-worn sensor, m/s². A wrong length unit or
/// frame rate moves it by orders of magnitude (×100 for cm read as m, ×4 for 120 Hz read as
/// 60 Hz), which this band catches; real human motion sits inside it.
const ACC_RMS_BAND: std::ops::RangeInclusive<f64> = 0.05..=40.0;

#[test]
fn every_real_clip_prepares_with_sane_virtual_imus() {
    let Some(data) = shared_data() else { return };
    let found = prepare::discover(&[data.join("mocap"), data.join("smpl_motion")]);
    assert!(found.errors.is_empty(), "{:?}", found.errors);
    // Only the ASF skeletons are skipped (read with their AMC files); the AIST++ pickle is
    // read by the safe pickle reader.
    let skipped: Vec<String> = found
        .skipped
        .iter()
        .map(|(p, _)| p.display().to_string())
        .collect();
    assert!(skipped.iter().all(|p| p.ends_with(".asf")), "{skipped:?}");
    // 9 BVH + 2 AMC + 1 npz + 1 pkl.
    assert_eq!(found.files.len(), 13, "{:#?}", found.files);
    let opts = PrepareOptions::default();
    println!(
        "{:<50} {:>6} {}",
        "sequence",
        "frames",
        SENSOR_LABELS.map(|l| format!("{l:>7}")).join("")
    );
    for file in &found.files {
        let p = prepare::prepare_file(file, &opts).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.motion.fps, 60.0);
        for (t, o) in p.imu.ori.iter().enumerate() {
            for (k, r) in o.iter().enumerate() {
                assert!(
                    is_rotation(r, ORTHONORMAL_TOL),
                    "{}: frame {t} sensor {k}",
                    file.name
                );
            }
        }
        let rms = p.imu.acc_rms();
        println!(
            "{:<50} {:>6} {}",
            file.name,
            p.meta.frames,
            rms.map(|v| format!("{v:>7.2}")).join("")
        );
        for (k, v) in rms.iter().enumerate() {
            assert!(
                ACC_RMS_BAND.contains(v),
                "{}: sensor {} acc RMS {v} m/s²",
                file.name,
                SENSOR_LABELS[k]
            );
        }
        // The tensors have the documented shapes.
        assert_eq!(p.data.x.len(), p.meta.frames * 15 * 12);
        assert_eq!(p.data.y.len(), p.meta.frames * 15 * 9);
    }
}
