use super::common::{
    HEAD, L_ANKLE, L_COLLAR, L_ELBOW, L_HIP, L_SHOULDER, L_WRIST, NECK, PELVIS, SPINE1, SPINE2,
    SPINE3, sym, uni,
};
use super::compose::scapular_rhythm;
use super::limits::{DEG, XYZ, axis_index};
use super::*;
use crate::stats::{format_table, joint_angle_ranges};
use crate::test_data::motion_of;
use aagc_body::fk;
use aagc_body::imu;
use aagc_body::rotation::Axis;
use aagc_body::rotation::{geodesic_angle, is_rotation};
use aagc_body::sensors::{NUM_SENSORS, SENSOR_NAMES};
use aagc_body::skeleton::NUM_JOINTS;
use aagc_body::skeleton::{JOINT_NAMES, MIRROR_JOINTS};
use aagc_body::{Mat3, Vec3};
use std::f64::consts::{PI, TAU};

/// Euler decomposition round trip, radians.
const EULER_TOL_RAD: f64 = 1e-9;
/// Slack on the joint limits for rounding in `global → local`, degrees.
const LIMIT_TOL_DEG: f64 = 1e-6;
/// Orthonormality of every output rotation.
const ORTHO_TOL: f64 = 1e-9;
/// Feet on the floor: the lower of the ankle and toe joints of the lower foot must be between
/// these heights in every grounded frame, metres. The toe joint sits 2.5 cm above the sole
/// when the foot is flat (plus the 0.5 cm clearance); with only the heel down (toes up ≤ 25°)
/// the lower of ankle (8 cm above the sole when flat) and toe joint stays below ~10 cm.
const FOOT_JOINT_MIN_M: f64 = 0.0;
const FOOT_JOINT_MAX_M: f64 = 0.12;
/// No sole point may sink below the floor by more than this (soft minimum), metres.
const SOLE_BELOW_FLOOR_M: f64 = 1e-3;
/// Mean measured gait speed vs the commanded one, relative.
const SPEED_REL_TOL: f64 = 0.01;
/// Pelvis vertical acceleration in mid-flight vs −g, m/s².
const FLIGHT_ACC_TOL: f64 = 0.05;

const ORDERS: [[Axis; 3]; 6] = [
    [Axis::X, Axis::Y, Axis::Z],
    [Axis::X, Axis::Z, Axis::Y],
    [Axis::Y, Axis::X, Axis::Z],
    [Axis::Y, Axis::Z, Axis::X],
    [Axis::Z, Axis::X, Axis::Y],
    [Axis::Z, Axis::Y, Axis::X],
];

#[test]
fn euler_round_trip_all_orders() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for order in ORDERS {
        for _ in 0..200 {
            let mut e = [0.0; 3];
            for (k, &ax) in order.iter().enumerate() {
                let lim = if k == 1 { 1.5 } else { 3.1 };
                e[axis_index(ax)] = uni(&mut rng, -lim, lim);
            }
            // Independent composition: aagc_body's euler_to_matrix with angles in order.
            let angles: Vec<f64> = order.iter().map(|&a| e[axis_index(a)]).collect();
            let r = aagc_body::rotation::euler_to_matrix(&order, &angles);
            assert!((euler_to_matrix_ordered(order, e) - r).amax() < 1e-12);
            let back = matrix_to_euler_ordered(order, &r);
            for k in 0..3 {
                assert!(
                    (back[k] - e[k]).abs() < EULER_TOL_RAD,
                    "{order:?} {e:?} {back:?}"
                );
            }
        }
    }
}

#[test]
fn limit_table_is_consistent() {
    for j in 0..NUM_JOINTS {
        let l = &JOINT_LIMITS[j];
        let mid = axis_index(l.order[1]);
        let [lo, hi] = l.range_deg[mid];
        assert!(
            lo > -90.0 && hi < 90.0,
            "{}: middle axis must stay inside ±90°",
            JOINT_NAMES[j]
        );
        for [lo, hi] in l.range_deg {
            assert!(lo < hi && lo >= -180.0 && hi <= 180.0);
        }
        // Right = mirror of left: x equal, y and z negated.
        let m = &JOINT_LIMITS[MIRROR_JOINTS[j]];
        assert_eq!(m.order, l.order);
        assert_eq!(m.range_deg[0], l.range_deg[0]);
        for k in 1..3 {
            assert_eq!(m.range_deg[k], [-l.range_deg[k][1], -l.range_deg[k][0]]);
        }
    }
}

#[test]
fn soft_clamp_keeps_inside_and_lands_inside() {
    for j in 0..NUM_JOINTS {
        let l = &JOINT_LIMITS[j];
        // Mid-range is left alone.
        let mid: [f64; 3] =
            std::array::from_fn(|k| 0.5 * (l.range_deg[k][0] + l.range_deg[k][1]) * DEG);
        let r = euler_to_matrix_ordered(l.order, mid);
        assert!(geodesic_angle(&clamp_to_limits(j, &r), &r) < 1e-12);
        // Anything ends up inside.
        let mut rng = ChaCha8Rng::seed_from_u64(j as u64);
        for _ in 0..50 {
            let aa = Vec3::new(sym(&mut rng, 3.0), sym(&mut rng, 3.0), sym(&mut rng, 3.0));
            let c = clamp_to_limits(j, &aagc_body::rotation::axis_angle_to_matrix(aa));
            assert!(is_rotation(&c, ORTHO_TOL));
            assert!(within_limits(j, &c, LIMIT_TOL_DEG), "{}", JOINT_NAMES[j]);
        }
    }
}

/// The documented anatomical signs, checked by forward kinematics of the rest skeleton.
#[test]
fn anatomical_signs_by_fk() {
    let skel = Skeleton::default();
    struct Case {
        what: &'static str,
        joint: usize,
        deg: [f64; 3],
        extra: Option<(usize, [f64; 3])>,
        tip: usize,
        base: usize,
        dir: Vec3,
    }
    let z = Vec3::z();
    let cases = [
        Case {
            what: "L hip flexion −x: knee forward",
            joint: 1,
            deg: [-40.0, 0.0, 0.0],
            extra: None,
            tip: 4,
            base: 1,
            dir: z,
        },
        Case {
            what: "R hip flexion −x: knee forward",
            joint: 2,
            deg: [-40.0, 0.0, 0.0],
            extra: None,
            tip: 5,
            base: 2,
            dir: z,
        },
        Case {
            what: "L hip abduction +z: knee to the left",
            joint: 1,
            deg: [0.0, 0.0, 30.0],
            extra: None,
            tip: 4,
            base: 1,
            dir: Vec3::x(),
        },
        Case {
            what: "R hip abduction −z: knee to the right",
            joint: 2,
            deg: [0.0, 0.0, -30.0],
            extra: None,
            tip: 5,
            base: 2,
            dir: -Vec3::x(),
        },
        Case {
            what: "knee flexion +x: ankle backwards",
            joint: 4,
            deg: [60.0, 0.0, 0.0],
            extra: None,
            tip: 7,
            base: 4,
            dir: -z,
        },
        Case {
            what: "ankle dorsiflexion −x: toes up",
            joint: 7,
            deg: [-30.0, 0.0, 0.0],
            extra: None,
            tip: 10,
            base: 7,
            dir: Vec3::y(),
        },
        Case {
            what: "spine flexion +x: neck forward",
            joint: 3,
            deg: [30.0, 0.0, 0.0],
            extra: None,
            tip: 12,
            base: 3,
            dir: z,
        },
        Case {
            what: "L shoulder z −90: arm hangs",
            joint: 16,
            deg: [0.0, 0.0, -90.0],
            extra: None,
            tip: 18,
            base: 16,
            dir: -Vec3::y(),
        },
        Case {
            what: "R shoulder z +90: arm hangs",
            joint: 17,
            deg: [0.0, 0.0, 90.0],
            extra: None,
            tip: 19,
            base: 17,
            dir: -Vec3::y(),
        },
        Case {
            what: "L hanging arm, x −90: arm forward",
            joint: 16,
            deg: [-90.0, 0.0, -90.0],
            extra: None,
            tip: 18,
            base: 16,
            dir: z,
        },
        Case {
            what: "L elbow flexion −y: forearm forward",
            joint: 18,
            deg: [0.0, -90.0, 0.0],
            extra: None,
            tip: 20,
            base: 18,
            dir: z,
        },
        Case {
            what: "R elbow flexion +y: forearm forward",
            joint: 19,
            deg: [0.0, 90.0, 0.0],
            extra: None,
            tip: 21,
            base: 19,
            dir: z,
        },
        Case {
            what: "L hanging arm, elbow flexion: forearm forward",
            joint: 16,
            deg: [0.0, 0.0, -90.0],
            extra: Some((18, [0.0, -90.0, 0.0])),
            tip: 20,
            base: 18,
            dir: z,
        },
        Case {
            what: "L wrist flexion −z: hand down",
            joint: 20,
            deg: [0.0, 0.0, -60.0],
            extra: None,
            tip: 22,
            base: 20,
            dir: -Vec3::y(),
        },
        Case {
            what: "head turn +y: face left",
            joint: 15,
            deg: [0.0, 90.0, 0.0],
            extra: None,
            tip: 15,
            base: 15,
            dir: Vec3::x(),
        },
    ];
    for c in cases {
        let mut local = fk::identity_pose();
        local[c.joint] =
            euler_to_matrix_ordered(JOINT_LIMITS[c.joint].order, c.deg.map(|d| d * DEG));
        if let Some((j, d)) = c.extra {
            local[j] = euler_to_matrix_ordered(JOINT_LIMITS[j].order, d.map(|d| d * DEG));
        }
        let g = fk::local_to_global(&local);
        let p = fk::joint_positions(&g, Vec3::zeros(), &skel);
        // How the bone direction changed from the rest pose (the face direction for the head).
        let r = fk::joint_positions(&fk::identity_pose(), Vec3::zeros(), &skel);
        let (now, rest) = if c.tip == c.base {
            (g[c.tip] * Vec3::z(), Vec3::z())
        } else {
            (
                (p[c.tip] - p[c.base]).normalize(),
                (r[c.tip] - r[c.base]).normalize(),
            )
        };
        let change = now - rest;
        assert!(change.dot(&c.dir) > 0.25, "{}: {rest:?} -> {now:?}", c.what);
    }
}

/// One shared sample for the checks below: seeds 1–4, clips 0–1, 30 s each (240 s).
fn pool() -> &'static [(Motion, ClipInfo)] {
    static POOL: std::sync::OnceLock<Vec<(Motion, ClipInfo)>> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        let skel = Skeleton::default();
        (1..=4)
            .flat_map(|s| (0..2).map(move |k| (s, k)))
            .map(|(s, k)| generate_clip_with_info(s, k, 30.0, &skel))
            .collect()
    })
}

#[test]
fn every_local_rotation_is_a_rotation_inside_the_limits() {
    let mut worst = [0.0f64; NUM_JOINTS];
    let mut frames = 0;
    for (m, _) in pool() {
        assert!(m.validate().is_ok());
        assert_eq!(m.fps, TARGET_FPS);
        for (g, l) in m.global.iter().zip(m.local()) {
            frames += 1;
            for j in 0..NUM_JOINTS {
                assert!(
                    is_rotation(&g[j], ORTHO_TOL),
                    "{}: {:e}",
                    JOINT_NAMES[j],
                    (g[j].transpose() * g[j] - Mat3::identity()).amax()
                );
                assert!(
                    within_limits(j, &l[j], LIMIT_TOL_DEG),
                    "{} outside limits: {:?}",
                    JOINT_NAMES[j],
                    joint_euler_deg(j, &l[j])
                );
                worst[j] = worst[j].max(geodesic_angle(&Mat3::identity(), &l[j]) / DEG);
            }
        }
    }
    eprintln!("{frames} frames inside the limits; largest local angle per joint (deg):");
    for j in 1..NUM_JOINTS {
        eprintln!("  {:<11} {:6.1}", JOINT_NAMES[j], worst[j]);
    }
}

#[test]
fn same_seed_same_clip_other_seed_other_clip() {
    let skel = Skeleton::default();
    let a = generate_clip(5, 2, 12.0, &skel);
    let b = generate_clip(5, 2, 12.0, &skel);
    assert_eq!(a, b);
    let c = generate_clip(6, 2, 12.0, &skel);
    let d = generate_clip(5, 3, 12.0, &skel);
    for other in [&c, &d] {
        let diff = a
            .global
            .iter()
            .zip(&other.global)
            .map(|(x, y)| geodesic_angle(&x[16], &y[16]))
            .fold(0.0, f64::max);
        assert!(
            diff > 10.0 * DEG,
            "clips should differ, max shoulder difference {diff}"
        );
    }
    // A shorter clip is a prefix of a longer one.
    let short = generate_clip(5, 2, 5.0, &skel);
    assert_eq!(short, a.slice(0..short.frames()));
}

#[test]
fn generate_splits_into_clips_independent_of_total() {
    let opts = ProceduralOptions {
        seed: 9,
        seconds: 100.0,
        clip_seconds: (20.0, 40.0),
        body: Body::Female,
    };
    let set = generate(&opts);
    let total: usize = set.iter().map(|(_, m)| m.frames()).sum();
    assert_eq!(total, 6000);
    for (k, (name, m)) in set.iter().enumerate() {
        assert_eq!(name, &format!("proc-s9-{k:04}"));
        assert_eq!(m.skeleton, Skeleton::smpl(Body::Female));
        if k + 1 < set.len() {
            assert!((20.0 * 60.0..=40.0 * 60.0).contains(&(m.frames() as f64)));
        }
    }
    let longer = generate(&ProceduralOptions {
        seconds: 200.0,
        ..opts.clone()
    });
    for (k, (name, m)) in set.iter().enumerate() {
        let (n2, m2) = &longer[k];
        assert_eq!(name, n2);
        assert_eq!(*m, m2.slice(0..m.frames()));
    }
    assert!(
        generate(&ProceduralOptions {
            seconds: -1.0,
            ..opts.clone()
        })
        .is_empty()
    );
    assert!(
        generate(&ProceduralOptions {
            seconds: f64::NAN,
            ..opts.clone()
        })
        .is_empty()
    );
    // A tiny remainder joins the previous clip.
    let tiny = generate(&ProceduralOptions {
        seconds: 20.5,
        clip_seconds: (10.0, 10.0),
        ..opts
    });
    assert_eq!(tiny.len(), 2);
    assert_eq!(tiny[1].1.frames(), 630);
}

#[test]
fn feet_stay_on_the_floor_when_not_jumping() {
    let skel = Skeleton::default();
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let mut sole_lo = f64::INFINITY;
    let mut grounded = 0;
    let mut air = 0;
    for (m, info) in pool() {
        for (t, p) in m.joint_positions().iter().enumerate() {
            if info.airborne[t] {
                air += 1;
                continue;
            }
            grounded += 1;
            let h = [7, 8, 10, 11]
                .iter()
                .map(|&j| p[j].y)
                .fold(f64::INFINITY, f64::min);
            lo = lo.min(h);
            hi = hi.max(h);
            let s = sole_points(&skel, &m.global[t], p);
            sole_lo = sole_lo.min(s.iter().map(|q| q.y).fold(f64::INFINITY, f64::min));
        }
    }
    eprintln!(
        "{grounded} grounded frames: lowest foot joint {lo:.3}..{hi:.3} m, lowest sole point {sole_lo:.4} m; {air} airborne frames"
    );
    assert!(lo >= FOOT_JOINT_MIN_M && hi <= FOOT_JOINT_MAX_M);
    assert!(sole_lo >= -SOLE_BELOW_FLOOR_M);
    assert!(air > 0, "the sample should contain jumps");
}

#[test]
fn gait_moves_the_pelvis_at_the_commanded_speed() {
    let mut n = 0;
    for (m, info) in pool() {
        for s in &info.segments {
            let Some(v) = s.speed_mps else { continue };
            let (a, b) = (
                ((s.start_s + FADE_SECONDS) * TARGET_FPS) as usize,
                ((s.end_s - FADE_SECONDS) * TARGET_FPS) as usize,
            );
            // `pelvis[t + 1]` is read for t < b, so b must be a frame index.
            if b >= m.frames() || b <= a + 30 {
                continue;
            }
            let path: f64 = (a..b)
                .map(|t| {
                    let d = m.pelvis[t + 1] - m.pelvis[t];
                    (d.x * d.x + d.z * d.z).sqrt()
                })
                .sum();
            let measured = path / ((b - a) as f64 / TARGET_FPS);
            let range = if s.kind == SegmentKind::Run {
                2.5..=4.5
            } else {
                0.6..=2.0
            };
            assert!(range.contains(&v));
            assert!(
                (measured - v).abs() < SPEED_REL_TOL * v,
                "{:?}: commanded {v:.2} m/s, measured {measured:.2}",
                s.kind
            );
            n += 1;
        }
    }
    assert!(n > 3, "only {n} gait segments checked");
}

#[test]
fn jumps_fly_ballistically() {
    let mut checked = 0;
    let mut free = 0;
    for (m, info) in pool() {
        let y: Vec<f64> = m.pelvis.iter().map(|p| p.y).collect();
        // Nowhere does the pelvis fall faster than gravity.
        for t in 1..m.frames() - 1 {
            let acc = (y[t + 1] + y[t - 1] - 2.0 * y[t]) * TARGET_FPS * TARGET_FPS;
            assert!(
                acc >= -GRAVITY_MPS2 - FLIGHT_ACC_TOL,
                "frame {t}: {acc} m/s²"
            );
        }
        for t in 3..m.frames() - 3 {
            // Mid-flight of a jump: airborne for ±3 frames, inside a jump segment.
            if !(t - 3..=t + 3).all(|u| info.airborne[u]) {
                continue;
            }
            let ts = t as f64 / TARGET_FPS;
            let in_jump = info.segments.iter().any(|s| {
                s.kind == SegmentKind::Jump
                    && ts > s.start_s + FADE_SECONDS
                    && ts < s.end_s - FADE_SECONDS
            });
            let e = info
                .segments
                .iter()
                .find(|s| s.start_s <= ts && ts < s.end_s);
            if !in_jump || e.map(|s| s.kind) != Some(SegmentKind::Jump) {
                continue;
            }
            // The lift window holds the take-off and landing ramps (2 × 0.14–0.2 s) around
            // the flight (2 v0 / g = 0.22–0.53 s): at least 30 % of it must be free fall.
            let acc = (y[t + 1] + y[t - 1] - 2.0 * y[t]) * TARGET_FPS * TARGET_FPS;
            checked += 1;
            if (acc + GRAVITY_MPS2).abs() < FLIGHT_ACC_TOL {
                free += 1;
            }
        }
    }
    eprintln!(
        "{checked} mid-air frames of jumps, {free} in free fall (|a_y + g| < {FLIGHT_ACC_TOL} m/s²)"
    );
    assert!(checked > 20, "too few flight frames ({checked})");
    assert!(free as f64 >= 0.3 * checked as f64);
}

#[test]
fn imu_accelerations_and_speeds_are_human() {
    let mut rows = Vec::new();
    for (m, _) in pool() {
        let imu = imu::synthesize(m, 4);
        let rms = imu.acc_rms();
        let peak: [f64; NUM_SENSORS] =
            std::array::from_fn(|k| imu.acc.iter().map(|a| a[k].norm()).fold(0.0, f64::max));
        let vmax = (1..m.frames())
            .map(|t| {
                let d = m.pelvis[t] - m.pelvis[t - 1];
                (d.x * d.x + d.z * d.z).sqrt() * TARGET_FPS
            })
            .fold(0.0, f64::max);
        rows.push((rms, peak, vmax));
    }
    eprintln!("per 60 s clip: acc RMS (peak) per sensor, m/s²; max pelvis speed");
    eprintln!("  {}", SENSOR_NAMES.join("  "));
    for (rms, peak, v) in &rows {
        let cells: Vec<String> = (0..NUM_SENSORS)
            .map(|k| format!("{:5.2} ({:5.1})", rms[k], peak[k]))
            .collect();
        eprintln!("  {}  | {v:.2} m/s", cells.join(" "));
        for k in 0..NUM_SENSORS {
            assert!(
                (0.3..30.0).contains(&rms[k]),
                "{}: RMS {}",
                SENSOR_NAMES[k],
                rms[k]
            );
        }
        assert!(*v < 6.0);
    }
}

/// A flat foot (heel and ball within this height of the lowest sole point), metres.
const FLAT_FOOT_M: f64 = 0.01;
/// Turning in place pivots the feet; frames turning faster than this are left out, rad/s.
const TURN_RATE_RAD_S: f64 = 0.3;
/// Horizontal heel speed of a flat foot while standing: 99th percentile and maximum, m/s.
/// (A first version of the side steps, lifting the foot 2 cm with the toes down and without
/// the abduction compensation, reached 0.65 m/s.)
const SLIDE_P99_MPS: f64 = 0.15;
const SLIDE_MAX_MPS: f64 = 0.5;

/// Heading of the pelvis (its forward axis projected on the floor), radians.
fn heading_of(g: &Mat3) -> f64 {
    let f = g * Vec3::z();
    f.x.atan2(f.z)
}

/// Side steps, kicks, bends and tiptoes keep the planted feet where they are: a foot lifts
/// clear before it moves sideways and comes straight down, so a flat foot does not slide.
#[test]
fn standing_flat_feet_do_not_slide() {
    let skel = Skeleton::default();
    let mut speeds = Vec::new();
    for (m, info) in pool() {
        let jp = m.joint_positions();
        let soles: Vec<_> = (0..m.frames())
            .map(|t| sole_points(&skel, &m.global[t], &jp[t]))
            .collect();
        let flat = |t: usize, f: usize| {
            let lo = soles[t].iter().map(|q| q.y).fold(f64::INFINITY, f64::min);
            soles[t][3 * f].y < lo + FLAT_FOOT_M && soles[t][3 * f + 1].y < lo + FLAT_FOOT_M
        };
        for s in info
            .segments
            .iter()
            .filter(|s| s.kind == SegmentKind::Stand)
        {
            let a = ((s.start_s + FADE_SECONDS) * TARGET_FPS) as usize;
            let b = (((s.end_s - FADE_SECONDS) * TARGET_FPS) as usize).min(m.frames() - 1);
            for t in a..b {
                if info.airborne[t] || info.airborne[t + 1] {
                    continue;
                }
                let mut turn =
                    heading_of(&m.global[t + 1][PELVIS]) - heading_of(&m.global[t][PELVIS]);
                turn = (turn + PI).rem_euclid(TAU) - PI;
                if turn.abs() * TARGET_FPS > TURN_RATE_RAD_S {
                    continue;
                }
                for f in 0..2 {
                    if flat(t, f) && flat(t + 1, f) {
                        let d = soles[t + 1][3 * f] - soles[t][3 * f];
                        speeds.push((d.x * d.x + d.z * d.z).sqrt() * TARGET_FPS);
                    }
                }
            }
        }
    }
    speeds.sort_by(f64::total_cmp);
    let n = speeds.len();
    assert!(n > 300, "only {n} flat-foot frames");
    let (p99, max) = (speeds[(n - 1) * 99 / 100], speeds[n - 1]);
    eprintln!(
        "{n} flat-foot frames standing: heel speed p50 {:.3}, p99 {p99:.3}, max {max:.3} m/s",
        speeds[n / 2]
    );
    assert!(p99 < SLIDE_P99_MPS && max < SLIDE_MAX_MPS);
}

/// Arm direction kept by the scapulohumeral rhythm, radians.
const ARM_DIR_TOL_RAD: f64 = 1e-9;

/// The rhythm lifts the shoulder joint with the arm's elevation and leaves the arm pointing
/// where it pointed: checked on joint positions by forward kinematics.
#[test]
fn scapular_rhythm_moves_the_shoulder_not_the_arm() {
    let skel = Skeleton::default();
    // (left shoulder z: −85 hanging, 0 T-pose, +80 overhead; shoulder rise, metres).
    // Clavicle elevation is ~0 with the arm down and 30–45° overhead; the collar–shoulder
    // bone is ~0.12 m long.
    let cases = [(-85.0, 0.0, 0.003), (0.0, 0.01, 0.05), (80.0, 0.03, 0.09)];
    let mut last_rise = -1.0;
    for (z, lo, hi) in cases {
        let mut local = fk::identity_pose();
        local[L_SHOULDER] = euler_to_matrix_ordered(XYZ, [0.0, 0.0, z * DEG]);
        local[L_SHOULDER + 1] = euler_to_matrix_ordered(XYZ, [0.0, 0.0, -z * DEG]);
        let mut after = local;
        scapular_rhythm(&mut after, 1.0);
        let p0 = fk::joint_positions(&fk::local_to_global(&local), Vec3::zeros(), &skel);
        let p1 = fk::joint_positions(&fk::local_to_global(&after), Vec3::zeros(), &skel);
        for k in 0..2 {
            let (sh, el) = (L_SHOULDER + k, L_ELBOW + k);
            let d0 = (p0[el] - p0[sh]).normalize();
            let d1 = (p1[el] - p1[sh]).normalize();
            assert!(d0.cross(&d1).norm() < ARM_DIR_TOL_RAD && d0.dot(&d1) > 0.0);
            let rise = p1[sh].y - p0[sh].y;
            assert!(
                (lo..=hi).contains(&rise),
                "{}: arm z {z}: shoulder rises {rise:.4} m",
                JOINT_NAMES[sh]
            );
            assert!(within_limits(
                L_COLLAR + k,
                &after[L_COLLAR + k],
                LIMIT_TOL_DEG
            ));
            if k == 0 {
                assert!(rise > last_rise);
                last_rise = rise;
            }
        }
    }
}

/// Coverage floor: on the 240 s pool, the p1..p99 range of these Euler components must span
/// at least `COVERAGE_SHARE` of the range in the 12 real clips of `shared/data` (CMU walking,
/// jumping jacks, soccer and dance moves, Meta dab / jump / wave, AIST++ break dance) as
/// printed by `aagc stats` — (joint, axis, real p1, real p99), degrees. Components dominated
/// by retargeting offsets (ankle y/z, collar z, hands) are left out.
const REAL_RANGES: [(usize, usize, f64, f64); 16] = [
    (SPINE1, 0, -11.0, 36.0),
    (SPINE1, 1, -15.0, 13.0),
    (SPINE1, 2, -11.0, 14.0),
    (SPINE2, 0, -12.0, 15.0),
    (SPINE3, 0, -18.0, 30.0),
    (SPINE3, 1, -20.0, 7.0),
    (NECK, 0, -22.0, 35.0),
    (NECK, 1, -32.0, 14.0),
    (HEAD, 1, -23.0, 21.0),
    (L_HIP, 2, -15.0, 41.0),
    (L_ANKLE, 0, -49.0, 22.0),
    (L_COLLAR, 1, -27.0, 21.0),
    (L_SHOULDER, 0, -67.0, 34.0),
    (L_ELBOW, 1, -128.0, 12.0),
    (L_WRIST, 0, -25.0, 42.0),
    (L_WRIST, 2, -40.0, 66.0),
];
const COVERAGE_SHARE: f64 = 0.5;

#[test]
fn covers_half_of_the_real_ranges() {
    let ms: Vec<&Motion> = pool().iter().map(|(m, _)| m).collect();
    let r = crate::stats::joint_angle_ranges(&ms);
    let mut short = Vec::new();
    for (j, k, lo, hi) in REAL_RANGES {
        let [a, b] = r[j].euler_deg[k];
        let share = (b - a) / (hi - lo);
        eprintln!(
            "  {:<10} {}: synth {a:6.1}..{b:6.1}, real {lo:6.1}..{hi:6.1}: {:3.0} %",
            JOINT_NAMES[j],
            ["x", "y", "z"][k],
            100.0 * share
        );
        if share < COVERAGE_SHARE {
            short.push(format!("{} {}", JOINT_NAMES[j], ["x", "y", "z"][k]));
        }
    }
    assert!(short.is_empty(), "too narrow: {short:?}");
}

/// A report, not a check: timing of 10 minutes, IMU statistics per segment kind against the
/// real TransPose example recording, speeds and angle ranges. Run with
/// `cargo test -p aagc-data --release report_ten_minutes -- --ignored --nocapture`.
#[test]
#[ignore]
fn report_ten_minutes() {
    let t0 = std::time::Instant::now();
    let set = generate(&ProceduralOptions {
        seconds: 600.0,
        ..ProceduralOptions::default()
    });
    let t_gen = t0.elapsed();
    let t1 = std::time::Instant::now();
    let imus: Vec<imu::Imu> = set.iter().map(|(_, m)| imu::synthesize(m, 4)).collect();
    let t_imu = t1.elapsed();
    let frames: usize = set.iter().map(|(_, m)| m.frames()).sum();
    eprintln!(
        "10 min = {frames} frames in {} clips: generate {:.2} s, IMU synthesis {:.2} s",
        set.len(),
        t_gen.as_secs_f64(),
        t_imu.as_secs_f64()
    );
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/imu/transpose_example/acc.npy"
    );
    match ndarray_npy::read_npy::<_, ndarray::Array3<f32>>(path) {
        Ok(a) => {
            let n = a.shape()[0];
            let rms: Vec<String> = (0..NUM_SENSORS)
                .map(|k| {
                    let s: f64 = (0..n)
                        .map(|t| (0..3).map(|c| f64::from(a[[t, k, c]]).powi(2)).sum::<f64>())
                        .sum();
                    format!("{:5.1}", (s / n as f64).sqrt())
                })
                .collect();
            eprintln!(
                "real TransPose example ({n} frames) acc RMS: {}",
                rms.join(" ")
            );
        }
        Err(e) => eprintln!("skipped real reference: {path}: {e}"),
    }
    let skel = Skeleton::default();
    let mut per_kind: std::collections::BTreeMap<&str, ([f64; NUM_SENSORS], usize)> =
        Default::default();
    let mut speeds: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
    for k in 0..set.len() {
        let (m, info) = generate_clip_with_info(1, k as u64, set[k].1.seconds(), &skel);
        assert_eq!(m, set[k].1);
        for s in &info.segments {
            let a = ((s.start_s + FADE_SECONDS) * TARGET_FPS) as usize;
            let b = (((s.end_s - FADE_SECONDS) * TARGET_FPS) as usize).min(m.frames());
            let e = per_kind
                .entry(s.kind.name())
                .or_insert(([0.0; NUM_SENSORS], 0));
            for t in a..b {
                for q in 0..NUM_SENSORS {
                    e.0[q] += imus[k].acc[t][q].norm_squared();
                }
                e.1 += 1;
            }
            if let Some(v) = s.speed_mps {
                speeds.entry(s.kind.name()).or_default().push(v);
            }
        }
    }
    eprintln!(
        "acc RMS per segment kind (interior frames), m/s²: {}",
        SENSOR_NAMES.join(" ")
    );
    for (kind, (sum, n)) in &per_kind {
        let v: Vec<String> = sum
            .iter()
            .map(|x| format!("{:5.1}", (x / (*n).max(1) as f64).sqrt()))
            .collect();
        eprintln!("  {kind:<7} {n:6} frames  {}", v.join(" "));
    }
    for (kind, v) in &speeds {
        let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = v.iter().cloned().fold(0.0, f64::max);
        eprintln!(
            "  {kind} speeds: {} segments, {lo:.2}..{hi:.2} m/s",
            v.len()
        );
    }
    let refs: Vec<&Motion> = set.iter().map(|(_, m)| m).collect();
    eprintln!(
        "{}",
        crate::stats::format_table(&[(
            "procedural 10 min",
            crate::stats::joint_angle_ranges(&refs)
        )])
    );
}

/// The `aagc stats` table on procedural motion and on a hand-built one (in the procedural tests
/// so that `stats` does not depend on the generator, only on its joint limits).
#[test]
fn table_lists_every_joint_and_group_with_units() {
    let skel = Skeleton::default();
    let synth = generate_clip(1, 0, 10.0, &skel);
    let manual = motion_of(16, Vec3::z(), &[-80.0; 30]);
    let rows = [
        ("synthetic", joint_angle_ranges(&[&synth])),
        ("by hand", joint_angle_ranges(&[&manual])),
    ];
    let t = format_table(&rows);
    eprintln!("{t}");
    assert!(t.contains("degrees"));
    assert!(t.contains("synthetic (600 frames)") && t.contains("by hand (30 frames)"));
    for name in JOINT_NAMES {
        assert!(t.lines().any(|l| l.starts_with(name)), "{name} missing");
    }
    // The hand-built shoulder: z = −80 exactly.
    let line = t.lines().find(|l| l.starts_with("L_Shoulder")).unwrap();
    assert!(line.contains("-80..-80"), "{line}");
    // Procedural motion lies inside the generator's limits.
    for j in 0..NUM_JOINTS {
        for k in 0..3 {
            let [lo, hi] = JOINT_LIMITS[j].range_deg[k];
            let [p1, p99] = rows[0].1[j].euler_deg[k];
            assert!(
                p1 >= lo - 1e-6 && p99 <= hi + 1e-6,
                "{} axis {k}",
                JOINT_NAMES[j]
            );
        }
    }
}
