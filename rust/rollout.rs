//! The low-level loop that drives an env towards one waypoint (one "segment").
//!
//! For `steps_per_waypoint` low-level steps the arm tracks the waypoint with the controller
//! of `controller.rs`. Gripper phases as in the paper, all configurable: the gripper is held
//! open for the first `open_steps` steps of an episode; during the movement phase of a
//! segment it keeps the previous waypoint's command; in the last `grip_steps` steps of a
//! segment the arm holds still while the gripper executes this waypoint's command. With a
//! `tolerance`, the movement phase ends early once the hand is that close to the waypoint.
//! The loop sums the segment's reward, notes success at any step, and stops at once when
//! the env terminates or truncates (it never steps an env past its end).
//!
//! The env is reached through the [`Stepper`] trait: the bindings implement it by calling a
//! Python env's `step`; the tests implement it with a small simulated arm.

use serde::{Deserialize, Serialize};

use crate::controller::{
    action, compose, gripper_value, quat_from_rotvec, tracking_error, ActionLayout, EeState, Gains,
    Target,
};
use crate::error::{invalid, Result};

/// What one low-level step returned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub success: bool,
}

/// An env the rollout can drive.
pub trait Stepper {
    type Error;
    /// The end effector in the current observation.
    fn ee(&mut self) -> std::result::Result<EeState, Self::Error>;
    /// One low-level step with `action`.
    fn step(&mut self, action: &[f64]) -> std::result::Result<StepOutcome, Self::Error>;
}

/// Settings of the segment loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RolloutConfig {
    /// Low-level steps per waypoint (the paper: 50).
    pub steps_per_waypoint: usize,
    /// Steps at the end of each segment with the arm still and the gripper acting.
    pub grip_steps: usize,
    /// Steps at the start of an episode with the gripper held open.
    pub open_steps: usize,
    /// End the movement phase early within this distance of the waypoint (metres).
    pub tolerance: Option<f64>,
    /// …and within this orientation error (radians), when the waypoint has one.
    pub rot_tolerance: f64,
    pub gains: Gains,
    /// Waypoints are offsets from the end effector's pose at reset (`true`) or world
    /// coordinates (`false`).
    pub relative_to_start: bool,
    /// The waypoint vector holds a rotation vector after the position.
    pub orientation: bool,
    /// The waypoint vector ends with a gripper command.
    pub gripper: bool,
    /// Keep tracking the waypoint while the gripper acts instead of a zero-motion action.
    /// Arms driven through a mocap body (Meta-World) need it: the mocap runs ahead of a
    /// lagging hand, and a zero delta would let the hand drift on towards the mocap.
    pub track_while_gripping: bool,
}

impl RolloutConfig {
    /// Entries in one waypoint vector.
    pub fn waypoint_dim(&self) -> usize {
        3 + if self.orientation { 3 } else { 0 } + usize::from(self.gripper)
    }

    pub fn validate(&self, layout: &ActionLayout) -> Result<()> {
        layout.validate()?;
        if self.steps_per_waypoint == 0 {
            return Err(invalid(
                "steps_per_waypoint",
                "expected at least 1 low-level step per waypoint",
            ));
        }
        if self.grip_steps >= self.steps_per_waypoint && self.gripper {
            return Err(invalid(
                "grip_steps",
                format!(
                    "expected fewer gripper steps than steps_per_waypoint ({}), got {}",
                    self.steps_per_waypoint, self.grip_steps
                ),
            ));
        }
        if let Some(t) = self.tolerance {
            if !(t.is_finite() && t >= 0.0) {
                return Err(invalid(
                    "tolerance",
                    format!("expected a distance >= 0, got {t}"),
                ));
            }
        }
        if !(self.rot_tolerance.is_finite() && self.rot_tolerance >= 0.0) {
            return Err(invalid(
                "rot_tolerance",
                format!("expected an angle >= 0, got {}", self.rot_tolerance),
            ));
        }
        for (name, v) in [("kp", self.gains.kp), ("kp_rot", self.gains.kp_rot)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(name, format!("expected a positive gain, got {v}")));
            }
        }
        if self.orientation && layout.rot_index.is_none() {
            return Err(invalid(
                "orientation",
                "orientation waypoints need rotation action dimensions (rot_index)",
            ));
        }
        if self.gripper && layout.gripper_index.is_none() {
            return Err(invalid(
                "gripper",
                "gripper waypoints need a gripper action dimension (gripper_index)",
            ));
        }
        Ok(())
    }
}

/// The outcome of one segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentResult {
    pub steps: usize,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    /// Whether any step of the segment reported success.
    pub success: bool,
    /// Distance (m) and orientation error (rad) to the waypoint after the segment.
    pub pos_error: f64,
    pub rot_error: f64,
}

/// Per-episode state of the segment loop.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    cfg: RolloutConfig,
    layout: ActionLayout,
    /// The gripper action currently held.
    gripper: f64,
    episode_steps: usize,
    start: Option<EeState>,
    action: Vec<f64>,
}

impl Rollout {
    pub fn new(cfg: RolloutConfig, layout: ActionLayout) -> Result<Self> {
        cfg.validate(&layout)?;
        let gripper = layout.gripper_open;
        let action = vec![0.0; layout.action_dim];
        Ok(Self {
            cfg,
            layout,
            gripper,
            episode_steps: 0,
            start: None,
            action,
        })
    }

    pub fn config(&self) -> &RolloutConfig {
        &self.cfg
    }

    pub fn layout(&self) -> &ActionLayout {
        &self.layout
    }

    /// Low-level steps taken since the last reset.
    pub fn episode_steps(&self) -> usize {
        self.episode_steps
    }

    /// Starts an episode whose end effector starts at `start`.
    pub fn reset(&mut self, start: EeState) {
        self.gripper = self.layout.gripper_open;
        self.episode_steps = 0;
        self.start = Some(start);
    }

    /// The world-frame target of waypoint vector `w` (`waypoint_dim` entries).
    pub fn target(&self, w: &[f64]) -> Result<Target> {
        let d = self.cfg.waypoint_dim();
        if w.len() != d {
            return Err(invalid(
                "waypoint",
                format!("expected {d} values, got {}", w.len()),
            ));
        }
        if let Some(i) = w.iter().position(|v| !v.is_finite()) {
            return Err(invalid(
                "waypoint",
                format!("expected finite values, got {} at index {i}", w[i]),
            ));
        }
        let start = self
            .start
            .ok_or_else(|| invalid("waypoint", "the rollout has not been reset"))?;
        let mut pos = [w[0], w[1], w[2]];
        let mut quat = None;
        if self.cfg.orientation {
            let q = quat_from_rotvec([w[3], w[4], w[5]]);
            quat = Some(match (self.cfg.relative_to_start, start.quat) {
                (true, Some(s)) => compose(q, s),
                _ => q,
            });
        }
        if self.cfg.relative_to_start {
            for i in 0..3 {
                pos[i] += start.pos[i];
            }
        }
        let grip = if self.cfg.gripper {
            Some(w[d - 1])
        } else {
            None
        };
        Ok(Target { pos, quat, grip })
    }

    /// Drives the env towards `target` for one segment.
    pub fn run<S: Stepper>(
        &mut self,
        env: &mut S,
        target: &Target,
    ) -> std::result::Result<SegmentResult, S::Error> {
        let cfg = &self.cfg;
        let total = cfg.steps_per_waypoint;
        let grip_steps = if target.grip.is_some() {
            cfg.grip_steps
        } else {
            0
        };
        let move_steps = total - grip_steps;
        let grip_cmd = target.grip.map(|g| gripper_value(&self.layout, g));
        let mut out = SegmentResult {
            steps: 0,
            reward: 0.0,
            terminated: false,
            truncated: false,
            success: false,
            pos_error: f64::NAN,
            rot_error: 0.0,
        };
        let mut k = 0;
        while k < total {
            let ee = env.ee()?;
            let moving = k < move_steps;
            if moving {
                if let Some(tol) = cfg.tolerance {
                    let (d, a) = tracking_error(target, &ee);
                    if d <= tol && a <= cfg.rot_tolerance {
                        // Close enough: skip to the gripper phase (or end the segment).
                        if grip_steps == 0 {
                            break;
                        }
                        k = move_steps;
                        continue;
                    }
                }
            }
            let gripper = if self.episode_steps < cfg.open_steps {
                self.layout.gripper_open
            } else if moving {
                self.gripper
            } else {
                grip_cmd.unwrap_or(self.gripper)
            };
            let drive = moving || cfg.track_while_gripping;
            action(
                &self.layout,
                &cfg.gains,
                target,
                &ee,
                drive,
                gripper,
                &mut self.action,
            );
            let r = env.step(&self.action)?;
            self.episode_steps += 1;
            out.steps += 1;
            out.reward += r.reward;
            out.success |= r.success;
            k += 1;
            if r.terminated || r.truncated {
                out.terminated = r.terminated;
                out.truncated = r.truncated;
                break;
            }
        }
        if let Some(g) = grip_cmd {
            self.gripper = g;
        }
        let (d, a) = tracking_error(target, &env.ee()?);
        out.pos_error = d;
        out.rot_error = a;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{orientation_error, Quat};

    /// A hand that moves by `pos_scale · clip(a)` per step (like a mocap or OSC delta arm),
    /// rotates by `rot_scale · a` about the world axes, and ends after `limit` steps.
    struct SimArm {
        pos: [f64; 3],
        quat: Quat,
        steps: usize,
        limit: usize,
        gripper_log: Vec<f64>,
        moved_log: Vec<bool>,
        goal: [f64; 3],
    }

    impl Stepper for SimArm {
        type Error = String;
        fn ee(&mut self) -> std::result::Result<EeState, String> {
            Ok(EeState {
                pos: self.pos,
                quat: Some(self.quat),
            })
        }
        fn step(&mut self, a: &[f64]) -> std::result::Result<StepOutcome, String> {
            if self.steps >= self.limit {
                return Err("stepped past the end".into());
            }
            for i in 0..3 {
                self.pos[i] += 0.01 * a[i];
            }
            let dq = quat_from_rotvec([0.1 * a[3], 0.1 * a[4], 0.1 * a[5]]);
            self.quat = compose(dq, self.quat);
            self.gripper_log.push(a[6]);
            self.moved_log.push(a[..6].iter().any(|v| *v != 0.0));
            self.steps += 1;
            let dist: f64 = (0..3)
                .map(|i| (self.pos[i] - self.goal[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            Ok(StepOutcome {
                reward: -dist,
                terminated: false,
                truncated: self.steps == self.limit,
                success: dist < 0.02,
            })
        }
    }

    fn arm(limit: usize) -> SimArm {
        SimArm {
            pos: [0.0, 0.6, 0.2],
            quat: [1.0, 0.0, 0.0, 0.0],
            steps: 0,
            limit,
            gripper_log: Vec::new(),
            moved_log: Vec::new(),
            goal: [0.1, 0.7, 0.1],
        }
    }

    fn layout() -> ActionLayout {
        ActionLayout {
            action_dim: 7,
            pos_index: 0,
            rot_index: Some(3),
            gripper_index: Some(6),
            absolute: false,
            pos_scale: 0.01,
            rot_scale: 0.1,
            action_low: vec![-1.0; 7],
            action_high: vec![1.0; 7],
            gripper_open: -1.0,
            gripper_close: 1.0,
        }
    }

    fn config() -> RolloutConfig {
        RolloutConfig {
            steps_per_waypoint: 50,
            grip_steps: 10,
            open_steps: 5,
            tolerance: None,
            rot_tolerance: 0.05,
            gains: Gains::default(),
            relative_to_start: false,
            orientation: true,
            gripper: true,
            track_while_gripping: false,
        }
    }

    fn start(r: &mut Rollout, a: &mut SimArm) {
        let ee = a.ee().unwrap();
        r.reset(ee);
    }

    #[test]
    fn reaches_position_and_orientation_and_runs_gripper_phases() {
        let mut r = Rollout::new(config(), layout()).unwrap();
        let mut a = arm(500);
        start(&mut r, &mut a);
        let t = r.target(&[0.1, 0.7, 0.1, 0.0, 0.0, 3.0, 1.0]).unwrap();
        let res = r.run(&mut a, &t).unwrap();
        assert_eq!(res.steps, 50);
        assert!(res.pos_error < 0.005, "{res:?}");
        assert!(res.rot_error < 0.01, "{res:?}");
        assert!(res.success);
        // Open for the first 5 steps, the held (open) command while moving, then close
        // with the arm still for the last 10.
        assert!(a.gripper_log[..40].iter().all(|&g| g == -1.0));
        assert!(a.gripper_log[40..].iter().all(|&g| g == 1.0));
        assert!(a.moved_log[40..].iter().all(|m| !m));
        // The next segment holds the closed gripper while moving and opens at its end.
        let t2 = r.target(&[0.0, 0.6, 0.2, 0.0, 0.0, 0.0, -1.0]).unwrap();
        r.run(&mut a, &t2).unwrap();
        assert!(a.gripper_log[50..90].iter().all(|&g| g == 1.0));
        assert!(a.gripper_log[90..].iter().all(|&g| g == -1.0));
        assert_eq!(r.episode_steps(), 100);
    }

    #[test]
    fn rotation_crossing_pi_takes_the_short_way() {
        let mut cfg = config();
        cfg.gripper = false;
        let mut lay = layout();
        lay.gripper_index = None;
        let mut r = Rollout::new(cfg, lay).unwrap();
        let mut a = arm(500);
        a.quat = quat_from_rotvec([0.0, 0.0, 3.1]);
        start(&mut r, &mut a);
        // Target yaw -3.1 is 0.083 rad away through ±π, not 6.2 rad the long way.
        let t = r.target(&[0.0, 0.6, 0.2, 0.0, 0.0, -3.1]).unwrap();
        let res = r.run(&mut a, &t).unwrap();
        assert!(res.rot_error < 1e-3, "{res:?}");
        let e = orientation_error(t.quat.unwrap(), quat_from_rotvec([0.0, 0.0, 3.1]));
        assert!(e[2].abs() < 0.1);
    }

    #[test]
    fn stops_cleanly_when_the_env_truncates() {
        let mut r = Rollout::new(config(), layout()).unwrap();
        let mut a = arm(70);
        start(&mut r, &mut a);
        let t = r.target(&[0.1, 0.7, 0.1, 0.0, 0.0, 0.0, 1.0]).unwrap();
        assert!(!r.run(&mut a, &t).unwrap().truncated);
        let res = r.run(&mut a, &t).unwrap();
        assert!(res.truncated && res.steps == 20, "{res:?}");
        assert_eq!(a.steps, 70);
    }

    #[test]
    fn tracking_while_gripping_keeps_driving_towards_the_waypoint() {
        let mut cfg = config();
        cfg.track_while_gripping = true;
        cfg.steps_per_waypoint = 20;
        let mut r = Rollout::new(cfg, layout()).unwrap();
        let mut a = arm(500);
        start(&mut r, &mut a);
        // 15 cm away: 10 movement steps cover 10 cm, the gripper phase the rest.
        let t = r.target(&[0.0, 0.75, 0.2, 0.0, 0.0, 0.0, 1.0]).unwrap();
        let res = r.run(&mut a, &t).unwrap();
        assert!(res.pos_error < 1e-6, "{res:?}");
        assert!(a.moved_log[10..15].iter().all(|m| *m));
        assert!(a.gripper_log[10..].iter().all(|&g| g == 1.0));
    }

    #[test]
    fn tolerance_ends_the_movement_phase_early() {
        let mut cfg = config();
        cfg.tolerance = Some(0.01);
        let mut r = Rollout::new(cfg, layout()).unwrap();
        let mut a = arm(500);
        start(&mut r, &mut a);
        let t = r.target(&[0.0, 0.65, 0.2, 0.0, 0.0, 0.0, 1.0]).unwrap();
        let res = r.run(&mut a, &t).unwrap();
        // 5 cm at 1 cm per step, then the 10 gripper steps.
        assert!(res.steps < 20, "{res:?}");
        assert!(a.gripper_log.iter().rev().take(10).all(|&g| g == 1.0));
    }

    #[test]
    fn waypoints_relative_to_start_are_offsets_of_the_start_pose() {
        let mut cfg = config();
        cfg.relative_to_start = true;
        let r = {
            let mut r = Rollout::new(cfg, layout()).unwrap();
            let mut a = arm(10);
            a.quat = quat_from_rotvec([0.0, 0.0, 0.5]);
            start(&mut r, &mut a);
            r
        };
        let t = r.target(&[0.1, 0.0, -0.1, 0.0, 0.0, 0.2, 0.0]).unwrap();
        assert!(
            (t.pos[0] - 0.1).abs() < 1e-12
                && (t.pos[1] - 0.6).abs() < 1e-12
                && (t.pos[2] - 0.1).abs() < 1e-12
        );
        let e = orientation_error(t.quat.unwrap(), quat_from_rotvec([0.0, 0.0, 0.7]));
        assert!(e.iter().all(|v| v.abs() < 1e-9));
    }

    #[test]
    fn bad_waypoints_and_settings_name_the_argument() {
        let r = Rollout::new(config(), layout()).unwrap();
        assert!(r
            .target(&[0.0; 3])
            .unwrap_err()
            .to_string()
            .starts_with("waypoint:"));
        let mut cfg = config();
        cfg.grip_steps = 50;
        assert!(Rollout::new(cfg, layout())
            .unwrap_err()
            .to_string()
            .starts_with("grip_steps:"));
        let mut lay = layout();
        lay.rot_index = None;
        assert!(Rollout::new(config(), lay)
            .unwrap_err()
            .to_string()
            .starts_with("orientation:"));
        let mut r = Rollout::new(config(), layout()).unwrap();
        let mut a = arm(10);
        start(&mut r, &mut a);
        assert!(r
            .target(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 1.0])
            .unwrap_err()
            .to_string()
            .starts_with("waypoint:"));
    }
}
