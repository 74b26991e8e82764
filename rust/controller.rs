//! Waypoint tracking: the low-level action that moves an arm from its current end-effector
//! state towards a waypoint.
//!
//! Position: proportional control with clipping, `a = clip(kp · (target − ee) / pos_scale)`
//! for delta controllers (`pos_scale` is how far one unit of action moves the hand: 1 cm on
//! Meta-World, 5 cm on robosuite's OSC), or the target itself for absolute controllers.
//! Orientation: the error is computed on the rotation manifold — the rotation vector of
//! `q_target ⊗ q_current⁻¹`, taken along the shorter way round — so it never jumps at ±π the
//! way differences of wrapped Euler angles do.
//! Gripper: a waypoint's gripper command opens (≤ 0) or closes (> 0); the action writes the
//! interface's open or close value.

use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};

/// Quaternion `[w, x, y, z]`.
pub type Quat = [f64; 4];

fn qmul(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn qconj(q: Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

fn qnormalize(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n > 0.0 && n.is_finite() {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    } else {
        [1.0, 0.0, 0.0, 0.0]
    }
}

/// The unit quaternion of rotation vector `r` (axis × angle).
pub fn quat_from_rotvec(r: [f64; 3]) -> Quat {
    let angle = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    if angle < 1e-12 {
        return qnormalize([1.0, 0.5 * r[0], 0.5 * r[1], 0.5 * r[2]]);
    }
    let s = (0.5 * angle).sin() / angle;
    [(0.5 * angle).cos(), r[0] * s, r[1] * s, r[2] * s]
}

/// The rotation vector of unit quaternion `q`, with angle in [0, π] (the shorter way).
pub fn rotvec_from_quat(q: Quat) -> [f64; 3] {
    let q = qnormalize(q);
    // q and -q are the same rotation: pick w >= 0 for the shorter way round.
    let q = if q[0] < 0.0 {
        [-q[0], -q[1], -q[2], -q[3]]
    } else {
        q
    };
    let v = (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if v < 1e-12 {
        return [2.0 * q[1], 2.0 * q[2], 2.0 * q[3]];
    }
    let angle = 2.0 * v.atan2(q[0]);
    [q[1] / v * angle, q[2] / v * angle, q[3] / v * angle]
}

/// The world-frame rotation vector that takes orientation `current` to `target`.
pub fn orientation_error(target: Quat, current: Quat) -> [f64; 3] {
    rotvec_from_quat(qmul(qnormalize(target), qconj(qnormalize(current))))
}

/// Composition `a ⊗ b` of unit quaternions (apply `b`, then `a`).
pub fn compose(a: Quat, b: Quat) -> Quat {
    qnormalize(qmul(a, b))
}

/// How the arm's action vector is laid out (the Rust side of a robot interface).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionLayout {
    /// Length of the action vector.
    pub action_dim: usize,
    /// First of the three action dimensions that move the hand's position.
    pub pos_index: usize,
    /// First of the three action dimensions that rotate the hand, if the arm rotates.
    pub rot_index: Option<usize>,
    /// The action dimension of the gripper, if there is one.
    pub gripper_index: Option<usize>,
    /// `true`: the position (and rotation) dimensions are absolute targets; `false`: deltas.
    pub absolute: bool,
    /// Metres of hand motion per unit of position action (delta controllers).
    pub pos_scale: f64,
    /// Radians of hand rotation per unit of rotation action (delta controllers).
    pub rot_scale: f64,
    /// Per-dimension clip of the action (the action space's bounds).
    pub action_low: Vec<f64>,
    pub action_high: Vec<f64>,
    /// Gripper action values that open and close the hand.
    pub gripper_open: f64,
    pub gripper_close: f64,
}

impl ActionLayout {
    pub fn validate(&self) -> Result<()> {
        let d = self.action_dim;
        if d == 0 {
            return Err(invalid("action_dim", "expected a positive action size"));
        }
        if self.pos_index + 3 > d {
            return Err(invalid(
                "pos_index",
                format!(
                    "position dimensions {}..{} exceed the action size {d}",
                    self.pos_index,
                    self.pos_index + 3
                ),
            ));
        }
        if let Some(r) = self.rot_index {
            if r + 3 > d {
                return Err(invalid(
                    "rot_index",
                    format!(
                        "rotation dimensions {r}..{} exceed the action size {d}",
                        r + 3
                    ),
                ));
            }
        }
        if let Some(g) = self.gripper_index {
            if g >= d {
                return Err(invalid(
                    "gripper_index",
                    format!("gripper dimension {g} exceeds the action size {d}"),
                ));
            }
        }
        if self.action_low.len() != d || self.action_high.len() != d {
            return Err(invalid(
                "action_low",
                format!("expected {d} bounds per side"),
            ));
        }
        for (name, v) in [("pos_scale", self.pos_scale), ("rot_scale", self.rot_scale)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    name,
                    format!("expected a positive finite scale, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// Gains of the tracking controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    /// Fraction of the position error commanded per step (before clipping).
    pub kp: f64,
    /// Fraction of the orientation error commanded per step (before clipping).
    pub kp_rot: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            kp: 1.0,
            kp_rot: 1.0,
        }
    }
}

/// A waypoint in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    pub pos: [f64; 3],
    pub quat: Option<Quat>,
    /// Gripper command: > 0 closes, ≤ 0 opens.
    pub grip: Option<f64>,
}

/// The end effector as read from an observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EeState {
    pub pos: [f64; 3],
    pub quat: Option<Quat>,
}

/// Position error norm and orientation error angle between `ee` and `target`.
pub fn tracking_error(target: &Target, ee: &EeState) -> (f64, f64) {
    let d: f64 = (0..3)
        .map(|i| (target.pos[i] - ee.pos[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let a = match (target.quat, ee.quat) {
        (Some(t), Some(c)) => {
            let r = orientation_error(t, c);
            (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt()
        }
        _ => 0.0,
    };
    (d, a)
}

/// The gripper action value for command `g`.
pub fn gripper_value(layout: &ActionLayout, g: f64) -> f64 {
    if g > 0.0 {
        layout.gripper_close
    } else {
        layout.gripper_open
    }
}

/// The action that moves `ee` towards `target` (when `moving`) or holds the arm still (when
/// not), with the gripper action `gripper`. Written into `out` (`action_dim` entries).
pub fn action(
    layout: &ActionLayout,
    gains: &Gains,
    target: &Target,
    ee: &EeState,
    moving: bool,
    gripper: f64,
    out: &mut [f64],
) {
    out.fill(0.0);
    let p = layout.pos_index;
    if layout.absolute {
        // Absolute controllers hold the current pose when still.
        let goal = if moving { target.pos } else { ee.pos };
        out[p..p + 3].copy_from_slice(&goal);
    } else if moving {
        for i in 0..3 {
            out[p + i] = gains.kp * (target.pos[i] - ee.pos[i]) / layout.pos_scale;
        }
    }
    if let Some(r) = layout.rot_index {
        match (target.quat, ee.quat) {
            (Some(t), Some(c)) if layout.absolute => {
                let goal = if moving { t } else { c };
                out[r..r + 3].copy_from_slice(&rotvec_from_quat(goal));
            }
            (Some(t), Some(c)) if moving => {
                let e = orientation_error(t, c);
                for i in 0..3 {
                    out[r + i] = gains.kp_rot * e[i] / layout.rot_scale;
                }
            }
            (None, Some(c)) if layout.absolute => {
                out[r..r + 3].copy_from_slice(&rotvec_from_quat(c))
            }
            _ => {}
        }
    }
    if let Some(g) = layout.gripper_index {
        out[g] = gripper;
    }
    for i in 0..out.len() {
        out[i] = out[i].clamp(layout.action_low[i], layout.action_high[i]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn layout() -> ActionLayout {
        ActionLayout {
            action_dim: 7,
            pos_index: 0,
            rot_index: Some(3),
            gripper_index: Some(6),
            absolute: false,
            pos_scale: 0.05,
            rot_scale: 0.5,
            action_low: vec![-1.0; 7],
            action_high: vec![1.0; 7],
            gripper_open: -1.0,
            gripper_close: 1.0,
        }
    }

    #[test]
    fn rotvec_round_trips_and_takes_the_short_way() {
        for r in [
            [0.3, -0.2, 0.1],
            [0.0, 0.0, 3.0],
            [1e-9, 0.0, 0.0],
            [2.0, 1.0, -1.5],
        ] {
            let back = rotvec_from_quat(quat_from_rotvec(r));
            let n: f64 = r.iter().map(|v| v * v).sum::<f64>().sqrt();
            if n <= PI {
                for i in 0..3 {
                    assert!((back[i] - r[i]).abs() < 1e-9, "{r:?} -> {back:?}");
                }
            }
        }
        // 350° about z is -10° the short way.
        let q = quat_from_rotvec([0.0, 0.0, 350f64.to_radians()]);
        let r = rotvec_from_quat(q);
        assert!((r[2] + 10f64.to_radians()).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn orientation_error_has_no_jump_across_pi() {
        // Yaw targets just either side of ±π, current yaw π - 0.05: errors are small, never ~2π.
        let cur = quat_from_rotvec([0.0, 0.0, PI - 0.05]);
        for target_yaw in [PI - 0.01, -PI + 0.01, -PI + 0.04] {
            let e = orientation_error(quat_from_rotvec([0.0, 0.0, target_yaw]), cur);
            let expected = (target_yaw - (PI - 0.05) + PI).rem_euclid(2.0 * PI) - PI;
            assert!(
                (e[2] - expected).abs() < 1e-9,
                "target {target_yaw}: {e:?} vs {expected}"
            );
            assert!(e[2].abs() < 0.1);
        }
        // q and -q are the same orientation: zero error.
        let q = quat_from_rotvec([0.4, -0.3, 0.2]);
        let e = orientation_error([-q[0], -q[1], -q[2], -q[3]], q);
        assert!(e.iter().all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn proportional_action_is_clipped_and_holds_still_when_asked() {
        let l = layout();
        let g = Gains::default();
        let t = Target {
            pos: [0.01, -0.5, 0.0],
            quat: Some(quat_from_rotvec([0.0, 0.0, 0.1])),
            grip: Some(1.0),
        };
        let ee = EeState {
            pos: [0.0, 0.0, 0.0],
            quat: Some([1.0, 0.0, 0.0, 0.0]),
        };
        let mut a = vec![0.0; 7];
        action(&l, &g, &t, &ee, true, -1.0, &mut a);
        assert!(
            (a[0] - 0.2).abs() < 1e-12 && a[1] == -1.0 && a[2] == 0.0,
            "{a:?}"
        );
        assert!((a[5] - 0.2).abs() < 1e-9 && a[3].abs() < 1e-12, "{a:?}");
        assert_eq!(a[6], -1.0);
        action(&l, &g, &t, &ee, false, gripper_value(&l, 1.0), &mut a);
        assert_eq!(a, vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn absolute_controllers_get_the_target_or_the_current_pose() {
        let mut l = layout();
        l.absolute = true;
        l.action_low = vec![-2.0; 7];
        l.action_high = vec![2.0; 7];
        let t = Target {
            pos: [0.3, 0.2, 1.1],
            quat: None,
            grip: None,
        };
        let ee = EeState {
            pos: [0.1, 0.0, 1.0],
            quat: Some(quat_from_rotvec([0.0, 0.5, 0.0])),
        };
        let mut a = vec![0.0; 7];
        action(&l, &Gains::default(), &t, &ee, true, 0.5, &mut a);
        assert_eq!(&a[..3], &[0.3, 0.2, 1.1]);
        assert!((a[4] - 0.5).abs() < 1e-12);
        action(&l, &Gains::default(), &t, &ee, false, 0.5, &mut a);
        assert_eq!(&a[..3], &[0.1, 0.0, 1.0]);
    }

    #[test]
    fn bad_layouts_name_the_field() {
        let mut l = layout();
        l.pos_index = 5;
        assert!(l
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("pos_index:"));
        let mut l = layout();
        l.gripper_index = Some(7);
        assert!(l
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("gripper_index:"));
        let mut l = layout();
        l.pos_scale = 0.0;
        assert!(l
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("pos_scale:"));
    }
}
