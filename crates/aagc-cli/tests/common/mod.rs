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

/// A small valid BVH on a skeleton with the momask (SMPL) naming, 40 frames at 60 Hz, in which
/// the left elbow bends steadily.
pub fn small_bvh() -> String {
    let joints = [
        ("Hips", None, [0.0, 0.9, 0.0]),
        ("LeftUpLeg", Some(0), [0.07, -0.09, 0.0]),
        ("LeftLeg", Some(1), [0.03, -0.38, 0.0]),
        ("LeftFoot", Some(2), [-0.01, -0.40, -0.04]),
        ("LeftToe", Some(3), [0.03, -0.06, 0.12]),
        ("RightUpLeg", Some(0), [-0.07, -0.09, 0.0]),
        ("RightLeg", Some(5), [-0.03, -0.38, 0.0]),
        ("RightFoot", Some(6), [0.01, -0.40, -0.04]),
        ("RightToe", Some(7), [-0.03, -0.06, 0.12]),
        ("Spine", Some(0), [0.0, 0.11, -0.03]),
        ("Spine1", Some(9), [0.0, 0.14, 0.0]),
        ("Spine2", Some(10), [0.0, 0.05, 0.03]),
        ("Neck", Some(11), [0.0, 0.21, -0.04]),
        ("Head", Some(12), [0.0, 0.06, 0.05]),
        ("LeftShoulder", Some(11), [0.08, 0.12, -0.03]),
        ("LeftArm", Some(14), [0.09, 0.03, -0.01]),
        ("LeftForeArm", Some(15), [0.26, -0.01, -0.03]),
        ("LeftHand", Some(16), [0.25, 0.01, 0.0]),
        ("RightShoulder", Some(11), [-0.08, 0.12, -0.03]),
        ("RightArm", Some(18), [-0.09, 0.03, -0.01]),
        ("RightForeArm", Some(19), [-0.26, -0.01, -0.03]),
        ("RightHand", Some(20), [-0.25, 0.01, 0.0]),
    ];
    let mut s = String::from("HIERARCHY\n");
    let mut depth_stack: Vec<usize> = Vec::new();
    for (i, (name, parent, off)) in joints.iter().enumerate() {
        while let Some(&top) = depth_stack.last() {
            if Some(top) == *parent {
                break;
            }
            depth_stack.pop();
            s.push_str("}\n");
        }
        let kw = if parent.is_none() { "ROOT" } else { "JOINT" };
        s.push_str(&format!(
            "{kw} {name}\n{{\nOFFSET {} {} {}\n",
            off[0], off[1], off[2]
        ));
        if i == 0 {
            s.push_str("CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n");
        } else {
            s.push_str("CHANNELS 3 Zrotation Yrotation Xrotation\n");
        }
        let is_leaf = !joints.iter().any(|j| j.1 == Some(i));
        if is_leaf {
            s.push_str("End Site\n{\nOFFSET 0 0 0.05\n}\n");
        }
        depth_stack.push(i);
    }
    for _ in depth_stack {
        s.push_str("}\n");
    }
    s.push_str("MOTION\nFrames: 40\nFrame Time: 0.0166667\n");
    for t in 0..40 {
        let mut v = vec![0.01 * t as f64, 0.9, 0.0, 0.0, 0.0, 0.0];
        for j in 1..joints.len() {
            let bend = if joints[j].0 == "LeftForeArm" {
                2.0 * t as f64
            } else {
                0.0
            };
            v.extend([0.0, bend, 0.0]);
        }
        let line: Vec<String> = v.iter().map(|x| format!("{x:.5}")).collect();
        s.push_str(&line.join(" "));
        s.push('\n');
    }
    s
}
