//! The translation building blocks of `aagc_body::translation` on real walking capture (CMU
//! walks of the corpus, prepared as `aagc prepare` does): the contact labels and the fusion,
//! fed with the ground truth's own feet, must walk the root where the capture walked it.
//! With true inputs the only errors left are the capture's foot sliding and the frames where
//! no foot is planted, so this checks the labels' threshold and the fusion rule, not a model.

use aagc_body::fk::joint_positions;
use aagc_body::translation::{
    FusionOptions, feet_relative, foot_contacts, fuse_translation, root_velocity, translation_drift,
};
use aagc_body::{Skeleton, Vec3};
use aagc_data::prepare::{self, PrepareOptions};
use aagc_tests::shared_data;

/// Walks of four CMU subjects (manifest description `walk` / `slow walk`).
const WALKS: [&str; 4] = [
    "corpus/cmu/przestr_daz/data/02/02_01.bvh.gz",
    "corpus/cmu/przestr_daz/data/05/05_01.bvh.gz",
    "corpus/cmu/przestr_daz/data/06/06_01.bvh.gz",
    "corpus/cmu/przestr_daz/data/07/07_04.bvh.gz",
];

/// A walk has a planted foot most of the time (stance is ~60 % of a gait cycle per foot).
const MIN_PLANTED: f64 = 0.7;
/// Drift of the contact-only trajectory (feet alone, zero regressed velocity), cm per metre
/// walked. Measured 10.4–20.2 cm/m on these walks (printed below; a root left on the spot
/// drifts 100 cm/m, a sign or rate error hundreds): a "planted" foot still moves at up to the
/// threshold's 0.48 m/s while it rolls from heel to toe, and the root's estimate follows it.
const MAX_CONTACT_ONLY_CM_PER_M: f64 = 25.0;
/// The same with the true root velocity where the feet are not trusted: measured 9.4–11.0
/// cm/m, the part of the drift that the contact frames' sliding causes.
const MAX_WITH_VELOCITY_CM_PER_M: f64 = 13.0;

#[test]
fn true_feet_walk_the_root_where_the_capture_went() {
    let Some(data) = shared_data() else { return };
    let paths: Vec<_> = WALKS.iter().map(|w| data.join(w)).collect();
    let found = prepare::discover(&paths);
    assert_eq!(found.files.len(), WALKS.len(), "{:?}", found.errors);
    println!(
        "{:<12} {:>6} {:>7} {:>8} {:>9} {:>9} {:>9}",
        "walk", "frames", "path m", "planted", "feet cm/m", "end cm", "+vel cm/m"
    );
    for file in &found.files {
        let p = prepare::prepare_file(file, &PrepareOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let m = &p.motion;
        let skeleton = Skeleton::smpl(p.meta.body);
        let pos: Vec<_> = m
            .global
            .iter()
            .zip(&m.pelvis)
            .map(|(g, &pelvis)| joint_positions(g, pelvis, &skeleton))
            .collect();
        let contacts = foot_contacts(&pos, m.fps);
        let planted =
            contacts.iter().filter(|c| c[0] || c[1]).count() as f64 / contacts.len() as f64;
        let prob: Vec<[f64; 2]> = contacts
            .iter()
            .map(|c| c.map(|v| f64::from(u8::from(v))))
            .collect();
        let feet = feet_relative(&pos);
        let opts = FusionOptions::default();
        let zero = vec![Vec3::zeros(); pos.len()];
        let feet_only = fuse_translation(&prob, &feet, &zero, m.fps, m.pelvis[0], opts).unwrap();
        let d = translation_drift(&feet_only, &m.pelvis, m.fps).unwrap();
        let vel = root_velocity(&m.pelvis, m.fps);
        let with_vel = fuse_translation(&prob, &feet, &vel, m.fps, m.pelvis[0], opts).unwrap();
        let dv = translation_drift(&with_vel, &m.pelvis, m.fps).unwrap();
        println!(
            "{:<12} {:>6} {:>7.2} {:>7.0}% {:>9.2} {:>9.2} {:>9.2}",
            file.name,
            pos.len(),
            d.path_m,
            planted * 100.0,
            d.cm_per_m,
            d.end_error_cm,
            dv.cm_per_m
        );
        assert!(d.path_m > 1.5, "{}: walks {} m", file.name, d.path_m);
        assert!(planted >= MIN_PLANTED, "{}: planted {planted}", file.name);
        assert!(
            d.cm_per_m < MAX_CONTACT_ONLY_CM_PER_M,
            "{}: {} cm/m",
            file.name,
            d.cm_per_m
        );
        assert!(
            dv.cm_per_m < MAX_WITH_VELOCITY_CM_PER_M,
            "{}: {} cm/m with the true velocity",
            file.name,
            dv.cm_per_m
        );
    }
}
