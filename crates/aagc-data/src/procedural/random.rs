//! Band-limited random motion of every joint around a random comfortable pose.

use super::common::{
    Action, Angles, HEAD, L_ELBOW, L_HIP, L_KNEE, L_SHOULDER, NECK, PELVIS, SPINE1, SPINE2, SPINE3,
    Sample, Side, Style, Wave, rest_angles, spread_spine, sym, uni,
};
use super::limits::JOINT_LIMITS;
use aagc_body::skeleton::NUM_JOINTS;
use rand_chacha::ChaCha8Rng;

/// Band-limited random motion of every joint around a random comfortable pose.
#[derive(Clone, Debug)]
pub(super) struct RandomMotion {
    center: Angles,
    waves: Vec<[Wave; 3]>,
    yaw: Wave,
}

impl RandomMotion {
    pub(super) fn new(rng: &mut ChaCha8Rng, s: &Style) -> Self {
        let mut center = rest_angles(s);
        let mut amp = [[0.0f64; 3]; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            for k in 0..3 {
                let [lo, hi] = JOINT_LIMITS[j].range_deg[k];
                if lo <= -180.0 {
                    continue;
                }
                // Torso, neck, head, collars and wrists sway over more of their range.
                let share = match j {
                    SPINE1 | SPINE2 | SPINE3 => 0.45,
                    NECK | HEAD | 20 | 21 => 0.3,
                    13 | 14 => 0.25,
                    _ => 0.2,
                };
                amp[j][k] = share * (hi - lo);
            }
        }
        let trunk = [uni(rng, -5.0, 25.0), sym(rng, 20.0), sym(rng, 15.0)];
        spread_spine(&mut center, trunk);
        // Comfortable centres and amplitudes (left-side anatomical degrees) for the big joints.
        for side in Side::BOTH {
            let hip = [-uni(rng, 0.0, 35.0), sym(rng, 15.0), uni(rng, -5.0, 22.0)];
            center.set(L_HIP, side, hip);
            center.set(L_KNEE, side, [uni(rng, 5.0, 40.0), 0.0, 0.0]);
            let (sx, sz) = (uni(rng, -110.0, 20.0), uni(rng, -95.0, 20.0));
            center.set(L_SHOULDER, side, [sx, sym(rng, 30.0), sz]);
            center.set(L_ELBOW, side, [sym(rng, 20.0), -uni(rng, 10.0, 100.0), 0.0]);
            let j = side.joint(L_HIP);
            amp[j] = [25.0, 15.0, 16.0];
            amp[side.joint(L_KNEE)] = [25.0, 3.0, 2.0];
            amp[side.joint(L_SHOULDER)] = [45.0, 30.0, 35.0];
            amp[side.joint(L_ELBOW)] = [25.0, 40.0, 5.0];
        }
        center.0[PELVIS] = [uni(rng, -5.0, 20.0), 0.0, 0.0];
        amp[PELVIS] = [10.0, 15.0, 8.0];
        let energy = uni(rng, 0.5, 1.1);
        let waves = (0..NUM_JOINTS)
            .map(|j| std::array::from_fn(|k| Wave::new(rng, amp[j][k] * energy, 0.1, 1.0)))
            .collect();
        let yaw_amp = uni(rng, 0.0, 0.7);
        let yaw = Wave::new(rng, yaw_amp, 0.05, 0.3);
        RandomMotion { center, waves, yaw }
    }
}

impl Action for RandomMotion {
    fn sample(&self, t: f64) -> Sample {
        let mut a = self.center;
        for j in 0..NUM_JOINTS {
            for k in 0..3 {
                a.0[j][k] += self.waves[j][k].at(t);
            }
        }
        let mut s = Sample::new(a);
        s.yaw_rate = self.yaw.at(t);
        s
    }
}
