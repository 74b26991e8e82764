//! The saved state of a [`SequentialBandit`]: `to_bytes` / `from_bytes`.
//!
//! Layout (little-endian): the magic `WPRLBNDT` (8 bytes), the format version
//! [`STATE_FORMAT_VERSION`] (u32), the payload's length (u64) and CRC-32 (u32), then the
//! payload: the whole learner in bincode 1 — every serialised field of `SequentialBandit`,
//! its `BanditConfig` included, in declaration order, without names. Reordering, retyping,
//! adding or removing such a field changes the format (and must bump the version);
//! `golden_bytes_do_not_drift` holds a committed example.
//!
//! Versions: 1 (the first), 2 (randomised prior functions: `EnsembleConfig::prior_scale` and
//! each member's prior network), 3 (the planner's `PlanConfig`, last field of the
//! configuration), 4 (`PlanConfig::execute_tail` and `carry_tail_episodes`), 5
//! (`PlanConfig::learn_on_prefix` and each dataset's later returns), 6
//! (`PlanConfig::whole_return_after`), 7 (`PlanConfig::carried_skips_random`), 8
//! (`PlanConfig::whole_return_weight`), 9 (`PlanConfig::gripper_flip_starts`), 10
//! (`PlanConfig::thompson_gripper_flip_prob`), 11
//! (`PlanConfig::thompson_gripper_flip_myopic`), 12
//! (`PlanConfig::thompson_gripper_sides`), 13
//! (`PlanConfig::thompson_gripper_flip_untried`), 14
//! (`PlanConfig::thompson_gripper_flip_until_worse`), 15
//! (`PlanConfig::thompson_gripper_flip_last`), 16 (`PlanConfig::noise_last_only`). Older data
//! still loads, as a learner without the later features that continues exactly as it would
//! have
//! (`rust/testdata/bandit-v{1,2,3,4,5,6,7,8,9,10,11,12,13,14,15}.bin`, the golden learner as each of those engines
//! wrote it, are the committed tests of it; version 2 differs from 3 only by the missing
//! `PlanConfig`, read as the paper's, 3 from 4 by the two missing settings, read as off,
//! 4 from 5 by the missing `learn_on_prefix`, read as off, and the datasets' missing
//! later returns, read as none, and 5 from 6 by the missing `whole_return_after`, read as
//! 1: the prefix return to the end of each phase, as version 5 learned, and 6 from 7 by the
//! missing `carried_skips_random`, read as off, and 7 from 8 by the missing
//! `whole_return_weight`, read as 0: the prefix return alone until `whole_return_after`,
//! 8 from 9 by the missing `gripper_flip_starts`, read as off, 9 from 10 by the
//! missing `thompson_gripper_flip_prob`, read as 0, 10 from 11 by the missing
//! `thompson_gripper_flip_myopic`, read as off, 11 from 12 by the missing
//! `thompson_gripper_sides`, read as off, 12 from 13 by the missing
//! `thompson_gripper_flip_untried`, read as off, 13 from 14 by the missing
//! `thompson_gripper_flip_until_worse`, read as off, 14 from 15 by the missing
//! `thompson_gripper_flip_last`, read as off, and 15 from 16 by the missing
//! `noise_last_only`, read as off). Formats 3 to 15 differ only in how many of
//! `PlanConfig`'s fields they hold (each appended its own at the end), so one reader,
//! `PlanConfigPrefix`, reads them all; a new planner setting is a field at the end of
//! `PlanConfig`, its name at the end of `plan_fields!`, and one line here.

use rand_pcg::Pcg64;
use serde::Deserialize;

use super::config::PlanConfigPrefix;
use super::{BanditConfig, Dataset, Phase, PlanConfig, SequentialBandit};
use crate::ensemble::{v1 as ensemble_v1, Ensemble, EnsembleConfig};
use crate::error::{Error, Result};
use crate::limits;

const MAGIC: &[u8; 8] = b"WPRLBNDT";
/// Version of the byte format written by [`SequentialBandit::to_bytes`].
pub const STATE_FORMAT_VERSION: u32 = 16;
/// The oldest version [`SequentialBandit::from_bytes`] reads.
const OLDEST_READABLE: u32 = 1;

/// A learner as an older version wrote it: the fields of [`SequentialBandit`], in order,
/// with the reward models `E`, `M`, the planner configuration `P` and the datasets `D` of
/// that version.
#[derive(Deserialize)]
struct SequentialBanditOld<E, M, P = (), D = DatasetV4> {
    config: BanditConfig<E, P>,
    ensembles: Vec<M>,
    datasets: Vec<D>,
    waypoint: usize,
    episode: usize,
    total_episodes: u64,
    rng: Pcg64,
}

/// Version 1: reward models without priors.
type SequentialBanditV1 = SequentialBanditOld<ensemble_v1::EnsembleConfig, ensemble_v1::Ensemble>;
/// Version 2: today's reward models, no `PlanConfig`.
type SequentialBanditV2 = SequentialBanditOld<EnsembleConfig, Ensemble>;
/// Versions 3 to 15: a `PlanConfig` of its first `F` fields (`PlanConfigPrefix`), with the
/// datasets `D` of that version.
type SequentialBanditPlan<const F: usize, D = Dataset> =
    SequentialBanditOld<EnsembleConfig, Ensemble, PlanConfigPrefix<F>, D>;

/// A dataset as versions 1 to 4 stored it: no later returns.
#[derive(Deserialize)]
struct DatasetV4 {
    input_dim: usize,
    x: Vec<f32>,
    y: Vec<f32>,
    best: Option<usize>,
    norm: (f32, f32),
}

impl From<DatasetV4> for Dataset {
    fn from(v: DatasetV4) -> Self {
        let DatasetV4 {
            input_dim,
            x,
            y,
            best,
            norm,
        } = v;
        Self {
            input_dim,
            x,
            y,
            best,
            norm,
            later_dim: 0,
            later: Vec::new(),
        }
    }
}

/// What an older planner configuration reads as today.
trait OldPlan {
    fn upgrade(self) -> PlanConfig;
}

impl OldPlan for () {
    /// Learners before format 3 planned as the paper does.
    fn upgrade(self) -> PlanConfig {
        PlanConfig::default()
    }
}

impl<const F: usize> OldPlan for PlanConfigPrefix<F> {
    fn upgrade(self) -> PlanConfig {
        self.0
    }
}

impl<E: Into<EnsembleConfig>, M: Into<Ensemble>, P: OldPlan + Copy, D: Into<Dataset>>
    From<SequentialBanditOld<E, M, P, D>> for SequentialBandit
{
    fn from(v: SequentialBanditOld<E, M, P, D>) -> Self {
        let plan = v.config.plan.upgrade();
        Self {
            config: v.config.upgrade(Into::into, plan),
            ensembles: v.ensembles.into_iter().map(Into::into).collect(),
            datasets: v.datasets.into_iter().map(Into::into).collect(),
            waypoint: v.waypoint,
            episode: v.episode,
            total_episodes: v.total_episodes,
            rng: v.rng,
            last_phase: Phase::Random,
        }
    }
}

impl SequentialBandit {
    /// The whole learner as bytes: magic, format version, length, CRC-32, then the state.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let payload = bincode::serialize(self)
            .map_err(|e| Error::Decode(format!("cannot encode state: {e}")))?;
        let mut out = Vec::with_capacity(payload.len() + 24);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&STATE_FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        out.extend_from_slice(&payload);
        Ok(out)
    }

    /// Reads bytes written by [`SequentialBandit::to_bytes`]; rejects foreign, truncated,
    /// corrupted or newer-format data with [`Error::Decode`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        if bytes.len() < 24 || &bytes[..8] != MAGIC {
            return Err(Error::Decode(
                "not a waypoint_rl bandit state (bad magic bytes)".into(),
            ));
        }
        let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
        if !(OLDEST_READABLE..=STATE_FORMAT_VERSION).contains(&version) {
            return Err(Error::Decode(format!(
                "format version {version} is not supported (this build reads versions {OLDEST_READABLE} to {STATE_FORMAT_VERSION})"
            )));
        }
        let mut len8 = [0u8; 8];
        len8.copy_from_slice(&bytes[12..20]);
        let len = u64::from_le_bytes(len8);
        let crc = u32::from_le_bytes([bytes[20], bytes[21], bytes[22], bytes[23]]);
        let payload = &bytes[24..];
        if payload.len() as u64 != len {
            return Err(Error::Decode(format!(
                "truncated or padded data: header says {len} payload bytes, found {}",
                payload.len()
            )));
        }
        if crc32fast::hash(payload) != crc {
            return Err(Error::Decode(
                "checksum mismatch: the data is corrupted".into(),
            ));
        }
        let malformed = |e: bincode::Error| Error::Decode(format!("malformed state: {e}"));
        fn old<T: serde::de::DeserializeOwned + Into<SequentialBandit>>(
            payload: &[u8],
        ) -> bincode::Result<SequentialBandit> {
            bincode::deserialize::<T>(payload).map(Into::into)
        }
        // Each version's planner fields: 1 in format 3, 3 in 4, then one more per format.
        let state: SequentialBandit = match version {
            1 => old::<SequentialBanditV1>(payload).map_err(malformed)?,
            2 => old::<SequentialBanditV2>(payload).map_err(malformed)?,
            3 => old::<SequentialBanditPlan<1, DatasetV4>>(payload).map_err(malformed)?,
            4 => old::<SequentialBanditPlan<3, DatasetV4>>(payload).map_err(malformed)?,
            5 => old::<SequentialBanditPlan<4>>(payload).map_err(malformed)?,
            6 => old::<SequentialBanditPlan<5>>(payload).map_err(malformed)?,
            7 => old::<SequentialBanditPlan<6>>(payload).map_err(malformed)?,
            8 => old::<SequentialBanditPlan<7>>(payload).map_err(malformed)?,
            9 => old::<SequentialBanditPlan<8>>(payload).map_err(malformed)?,
            10 => old::<SequentialBanditPlan<9>>(payload).map_err(malformed)?,
            11 => old::<SequentialBanditPlan<10>>(payload).map_err(malformed)?,
            12 => old::<SequentialBanditPlan<11>>(payload).map_err(malformed)?,
            13 => old::<SequentialBanditPlan<12>>(payload).map_err(malformed)?,
            14 => old::<SequentialBanditPlan<13>>(payload).map_err(malformed)?,
            15 => old::<SequentialBanditPlan<14>>(payload).map_err(malformed)?,
            _ => bincode::deserialize(payload).map_err(malformed)?,
        };
        state
            .config
            .validate()
            .map_err(|e| Error::Decode(format!("invalid stored configuration: {e}")))?;
        state.check_consistency()?;
        Ok(state)
    }

    /// Every decoded value against the (validated) configuration: the schedule's counters
    /// in range, one ensemble and one dataset per started waypoint, each ensemble of the
    /// configuration's shape with finite parameters, each dataset of the right width, at
    /// most [`limits::MAX_DATASET_ROWS`] rows of finite values and a best row among them.
    /// A state that passes is one the constructor and `observe` could have produced the
    /// shape of, so no later call can index out of range or allocate by a stored size.
    fn check_consistency(&self) -> Result<()> {
        let c = &self.config;
        let bad = |what: String| Err(Error::Decode(format!("inconsistent state: {what}")));
        if self.waypoint > c.num_waypoints {
            return bad(format!(
                "current waypoint {} beyond num_waypoints {}",
                self.waypoint, c.num_waypoints
            ));
        }
        if !self.done() && self.episode >= c.episodes_per_waypoint[self.waypoint] {
            return bad(format!(
                "episode {} of waypoint {} beyond its {} interactions",
                self.episode, self.waypoint, c.episodes_per_waypoint[self.waypoint]
            ));
        }
        let started = self.waypoint.min(c.num_waypoints - 1) + 1;
        if self.ensembles.len() != started || self.datasets.len() != started {
            return bad(format!(
                "{} ensembles and {} datasets for {started} started waypoints",
                self.ensembles.len(),
                self.datasets.len()
            ));
        }
        for (j, (e, ds)) in self.ensembles.iter().zip(&self.datasets).enumerate() {
            let dim = c.input_dim(j);
            if e.input_dim() != dim || e.config() != &c.ensemble || !e.is_consistent() {
                return bad(format!(
                    "waypoint {j}'s ensemble does not match the configuration"
                ));
            }
            let rows = ds.y.len();
            let ok = ds.input_dim == dim
                && rows <= limits::MAX_DATASET_ROWS
                && rows.checked_mul(dim) == Some(ds.x.len())
                && ds.later_dim == super::later_dim(c, j)
                && rows.checked_mul(ds.later_dim) == Some(ds.later.len())
                && ds.best.map_or(rows == 0, |b| b < rows)
                && ds
                    .x
                    .iter()
                    .chain(&ds.y)
                    .chain(&ds.later)
                    .all(|v| v.is_finite())
                && ds.norm.0.is_finite()
                && ds.norm.1.is_finite()
                && ds.norm.1 > 0.0;
            if !ok {
                return bad(format!(
                    "waypoint {j}'s dataset does not match the configuration"
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    use super::super::tests::{config, run, two_step_return};
    use super::super::{BanditConfig, Bounds, Episodes, Plan, Returns, Settings};
    use super::*;
    use crate::interrupt::Interrupt;

    #[test]
    fn save_load_continue_equals_never_stopping() {
        let mk = || SequentialBandit::new(config(1, 2, 2, vec![40, 40], 21)).unwrap();
        let mut straight = mk();
        let all = run(&mut straight, 70, 2);

        let mut first = mk();
        let mut ctx_rng = Pcg64::seed_from_u64(2);
        let mut plans = Vec::new();
        for _ in 0..45 {
            let c = [ctx_rng.random_range(-1.0..1.0)];
            let plan = first.plan(&c, true).unwrap();
            first
                .observe(
                    &c,
                    &plan.trajectory,
                    two_step_return(c[0], &plan.trajectory),
                )
                .unwrap();
            plans.push(plan.trajectory);
        }
        // An evaluation plan in between must not change what the learner does next.
        first.plan(&[0.3], false).unwrap();
        let bytes = first.to_bytes().unwrap();
        drop(first);
        let mut resumed = SequentialBandit::from_bytes(&bytes).unwrap();
        assert_eq!(resumed.current_waypoint(), 1);
        for _ in 45..70 {
            let c = [ctx_rng.random_range(-1.0..1.0)];
            let plan = resumed.plan(&c, true).unwrap();
            resumed
                .observe(
                    &c,
                    &plan.trajectory,
                    two_step_return(c[0], &plan.trajectory),
                )
                .unwrap();
            plans.push(plan.trajectory);
        }
        assert_eq!(plans[..45], all[..45]);
        assert_eq!(plans, all);
        assert_eq!(straight, resumed);
    }

    #[test]
    fn foreign_truncated_corrupted_and_newer_bytes_are_rejected() {
        let mut b = SequentialBandit::new(config(1, 2, 1, vec![10], 0)).unwrap();
        b.observe(&[0.1], &[0.2, 0.3], 1.0).unwrap();
        let bytes = b.to_bytes().unwrap();
        assert_eq!(SequentialBandit::from_bytes(&bytes).unwrap(), b);
        let msg = |r: Result<SequentialBandit>| r.unwrap_err().to_string();
        assert!(msg(SequentialBandit::from_bytes(
            b"PK\x03\x04 not ours at all, no"
        ))
        .contains("magic"));
        assert!(msg(SequentialBandit::from_bytes(&bytes[..bytes.len() - 7])).contains("truncated"));
        let mut corrupt = bytes.clone();
        let mid = corrupt.len() / 2;
        corrupt[mid] ^= 0x40;
        assert!(msg(SequentialBandit::from_bytes(&corrupt)).contains("checksum"));
        let mut newer = bytes.clone();
        newer[8..12].copy_from_slice(&(STATE_FORMAT_VERSION + 1).to_le_bytes());
        assert!(msg(SequentialBandit::from_bytes(&newer)).contains("version"));
    }

    /// FNV-1a, 64 bits: a hash with a fixed definition (std's may change between releases).
    fn fnv1a64(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
            (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
        })
    }

    /// The settings of the golden learner: every one off its default (the planner's set by
    /// `plan`; version 1 and 2 learners plan as with `PlanConfig::default()`).
    fn golden_config(plan: PlanConfig) -> BanditConfig {
        let bounds = Bounds {
            context_low: vec![-1.0, 0.0],
            context_high: vec![1.0, 0.5],
            waypoint_low: vec![-0.5, -0.5, -1.0],
            waypoint_high: vec![0.5, 0.5, 1.0],
        };
        let settings = Settings {
            num_waypoints: 2,
            episodes_per_waypoint: Episodes::PerWaypoint(vec![6, 8]),
            random_episodes: 2,
            thompson_episodes: 4,
            noise_episodes: 5,
            n_members: 3,
            hidden: vec![8, 4],
            lr: 3e-3,
            batch_size: 4,
            prior_scale: 0.0,
            train_steps: 3,
            min_samples: 2,
            n_starts: 2,
            random_starts: 1,
            start_sigma: 0.3,
            max_iter: 20,
            ftol: 1e-5,
            noise_prob: 0.7,
            noise_sigma: 0.2,
            gripper_index: Some(2),
            gripper_flip_prob: 0.4,
            reset_prob: 0.5,
            reset_until: 7,
            return_scale: 0.5,
            normalize_returns: true,
            joint_plan: plan.joint_plan,
            execute_tail: plan.execute_tail,
            carry_tail_episodes: plan.carry_tail_episodes,
            learn_on_prefix: plan.learn_on_prefix,
            whole_return_after: plan.whole_return_after,
            carried_skips_random: plan.carried_skips_random,
            whole_return_weight: plan.whole_return_weight,
            gripper_flip_starts: plan.gripper_flip_starts,
            thompson_gripper_flip_prob: plan.thompson_gripper_flip_prob,
            thompson_gripper_flip_myopic: plan.thompson_gripper_flip_myopic,
            thompson_gripper_sides: plan.thompson_gripper_sides,
            thompson_gripper_flip_untried: plan.thompson_gripper_flip_untried,
            thompson_gripper_flip_until_worse: plan.thompson_gripper_flip_until_worse,
            thompson_gripper_flip_last: plan.thompson_gripper_flip_last,
            noise_last_only: plan.noise_last_only,
            seed: 12345,
        };
        BanditConfig::from_settings(bounds, settings)
    }

    /// Plans (exploring) and observes `episodes` interactions on contexts `ctx(e)`, the
    /// return a fixed function of context and trajectory.
    fn drive(
        b: &mut SequentialBandit,
        episodes: std::ops::Range<usize>,
        ctx: impl Fn(usize) -> [f64; 2],
        ret: impl Fn(&[f64; 2], &[f64]) -> f64,
    ) -> Vec<Plan> {
        episodes
            .map(|e| {
                let c = ctx(e);
                let plan = b.plan(&c, true).unwrap();
                b.observe(&c, &plan.trajectory, ret(&c, &plan.trajectory))
                    .unwrap();
                plan
            })
            .collect()
    }

    /// The planner of the golden learner since format 8: `joint_plan`, `execute_tail` and
    /// `carry_tail_episodes` on, `whole_return_after` 0.5 and `whole_return_weight` 0.25,
    /// every other setting at its default (what `golden_bytes_do_not_drift` pins, and what
    /// the testdata files of formats 8 and later hold).
    fn golden_plan() -> PlanConfig {
        PlanConfig {
            joint_plan: true,
            execute_tail: true,
            carry_tail_episodes: true,
            whole_return_after: 0.5,
            whole_return_weight: 0.25,
            ..PlanConfig::default()
        }
    }

    /// Two waypoints, a freeze and member resets behind it.
    fn golden_learner(plan: PlanConfig) -> SequentialBandit {
        let mut b = SequentialBandit::new(golden_config(plan)).unwrap();
        drive(
            &mut b,
            0..10,
            |e| [0.1 * e as f64 - 0.4, 0.05 * e as f64],
            |c, t| c[0] - t.iter().map(|v| (v - 0.1).powi(2)).sum::<f64>(),
        );
        b
    }

    /// An older learner (`bytes`, format `version`, the golden learner with `plan` as that
    /// engine wrote it) loads as the learner this engine builds from the same settings, and
    /// both go on to plan and learn identically. Returns the loaded learner as it was read.
    fn loads_and_continues_as_it_would_have(
        bytes: &[u8],
        version: u32,
        plan: PlanConfig,
    ) -> SequentialBandit {
        assert_eq!(
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]),
            version
        );
        let read = SequentialBandit::from_bytes(bytes).unwrap();
        let (mut loaded, mut fresh) = (read.clone(), golden_learner(plan));
        assert_eq!(loaded, fresh);
        assert_eq!(loaded.config().plan, plan);
        let ctx = |e: usize| [0.3 - 0.1 * e as f64, 0.02 * e as f64];
        let ret = |c: &[f64; 2], t: &[f64]| c[0] - t.iter().map(|v| v.abs()).sum::<f64>();
        let a = drive(&mut loaded, 0..6, ctx, ret);
        let b = drive(&mut fresh, 0..6, ctx, ret);
        assert_eq!(a, b);
        assert_eq!(loaded.to_bytes().unwrap(), fresh.to_bytes().unwrap());
        read
    }

    /// The byte format and the learning it records, pinned. A change here means saved
    /// learners no longer load as they were, or learning changed.
    #[test]
    fn golden_bytes_do_not_drift() {
        let bytes = golden_learner(golden_plan()).to_bytes().unwrap();
        assert_eq!(
            (bytes.len(), crc32fast::hash(&bytes), fnv1a64(&bytes)),
            GOLDEN
        );
        let loaded = SequentialBandit::from_bytes(&bytes).unwrap();
        assert_eq!(loaded.to_bytes().unwrap(), bytes);
    }

    /// (length, CRC-32, FNV-1a-64) of `golden_learner(golden_plan()).to_bytes()` in format
    /// version 16 (the same learner as version 15 wrote in 8807 bytes:
    /// `rust/testdata/bandit-v15.bin`; 1 more for `noise_last_only`).
    const GOLDEN: (usize, u32, u64) = (8808, 0x607b_afec, 0xd60c_85ea_b098_f64e);

    /// `rust/testdata/bandit-v15.bin` is the golden learner with `golden_plan()` as the
    /// version-15 engine wrote it (commit 64b3890's format; its golden test pinned the same
    /// length, CRC-32 and FNV-1a): it loads with `noise_last_only` off and plans and learns
    /// as it did.
    #[test]
    fn version_15_learners_load_and_continue_as_they_would_have() {
        let v15: &[u8] = include_bytes!("../testdata/bandit-v15.bin");
        assert_eq!(
            (v15.len(), crc32fast::hash(v15), fnv1a64(v15)),
            (8807, 0x1042_dafe, 0xe274_36b9_e100_08c8)
        );
        let loaded = loads_and_continues_as_it_would_have(v15, 15, golden_plan());
        assert!(!loaded.config().plan.noise_last_only);
    }

    /// `rust/testdata/bandit-v14.bin` is the golden learner with `golden_plan()` as the
    /// version-14 engine wrote it (commit ca84157; its golden test pinned the same length,
    /// CRC-32 and FNV-1a): it loads with `thompson_gripper_flip_last` off and plans and
    /// learns as it did.
    #[test]
    fn version_14_learners_load_and_continue_as_they_would_have() {
        let v14: &[u8] = include_bytes!("../testdata/bandit-v14.bin");
        assert_eq!(
            (v14.len(), crc32fast::hash(v14), fnv1a64(v14)),
            (8806, 0x248b_83eb, 0x8599_0061_275f_9983)
        );
        let loaded = loads_and_continues_as_it_would_have(v14, 14, golden_plan());
        assert!(!loaded.config().plan.thompson_gripper_flip_last);
    }

    /// `rust/testdata/bandit-v13.bin` is the golden learner with `golden_plan()` as the
    /// version-13 engine wrote it (commit 589df34; its golden test pinned the same length,
    /// CRC-32 and FNV-1a): it loads with `thompson_gripper_flip_until_worse` off and plans
    /// and learns as it did.
    #[test]
    fn version_13_learners_load_and_continue_as_they_would_have() {
        let v13: &[u8] = include_bytes!("../testdata/bandit-v13.bin");
        assert_eq!(
            (v13.len(), crc32fast::hash(v13), fnv1a64(v13)),
            (8805, 0x7ee8_93c8, 0xb6ed_9a6e_012d_5778)
        );
        let loaded = loads_and_continues_as_it_would_have(v13, 13, golden_plan());
        assert!(!loaded.config().plan.thompson_gripper_flip_until_worse);
    }

    /// `rust/testdata/bandit-v12.bin` is the golden learner with `joint_plan`,
    /// `execute_tail` and `carry_tail_episodes` on, `whole_return_after` 0.5 and
    /// `whole_return_weight` 0.25 as the version-12 engine wrote it (commit 4990538; its
    /// golden test pinned the same length, CRC-32 and FNV-1a): it loads with
    /// `thompson_gripper_flip_untried` off and plans and learns as it did.
    #[test]
    fn version_12_learners_load_and_continue_as_they_would_have() {
        let v12: &[u8] = include_bytes!("../testdata/bandit-v12.bin");
        assert_eq!(
            (v12.len(), crc32fast::hash(v12), fnv1a64(v12)),
            (8804, 0x5967_ee39, 0x0c19_cbab_6fc6_3ca2)
        );
        let plan = golden_plan();
        let loaded = loads_and_continues_as_it_would_have(v12, 12, plan);
        assert!(!loaded.config().plan.thompson_gripper_flip_untried);
    }

    /// `rust/testdata/bandit-v11.bin` is the golden learner with `joint_plan`,
    /// `execute_tail` and `carry_tail_episodes` on, `whole_return_after` 0.5 and
    /// `whole_return_weight` 0.25 as the version-11 engine wrote it (commit 799a738; its
    /// golden test pinned the same length, CRC-32 and FNV-1a): it loads with
    /// `thompson_gripper_sides` off and plans and learns as it did.
    #[test]
    fn version_11_learners_load_and_continue_as_they_would_have() {
        let v11: &[u8] = include_bytes!("../testdata/bandit-v11.bin");
        assert_eq!(
            (v11.len(), crc32fast::hash(v11), fnv1a64(v11)),
            (8803, 0x564b_aef7, 0x576e_7585_0f76_5c6c)
        );
        let plan = golden_plan();
        let loaded = loads_and_continues_as_it_would_have(v11, 11, plan);
        assert!(!loaded.config().plan.thompson_gripper_sides);
    }

    /// `rust/testdata/bandit-v10.bin` is the golden learner with `joint_plan`,
    /// `execute_tail` and `carry_tail_episodes` on, `whole_return_after` 0.5 and
    /// `whole_return_weight` 0.25 as the version-10 engine wrote it (commit c60999c; its
    /// golden test pinned the same length, CRC-32 and FNV-1a): it loads with
    /// `thompson_gripper_flip_myopic` off and plans and learns as it did.
    #[test]
    fn version_10_learners_load_and_continue_as_they_would_have() {
        let v10: &[u8] = include_bytes!("../testdata/bandit-v10.bin");
        assert_eq!(
            (v10.len(), crc32fast::hash(v10), fnv1a64(v10)),
            (8802, 0xe660_2340, 0x6425_cd6b_284d_e730)
        );
        let plan = golden_plan();
        let loaded = loads_and_continues_as_it_would_have(v10, 10, plan);
        assert!(!loaded.config().plan.thompson_gripper_flip_myopic);
    }

    /// `rust/testdata/bandit-v9.bin` is the golden learner with `joint_plan`,
    /// `execute_tail` and `carry_tail_episodes` on, `whole_return_after` 0.5 and
    /// `whole_return_weight` 0.25 as the version-9 engine wrote it (commit 05b8f38; its
    /// golden test pinned the same length, CRC-32 and FNV-1a): it loads with
    /// `thompson_gripper_flip_prob` 0 and plans and learns as it did.
    #[test]
    fn version_9_learners_load_and_continue_as_they_would_have() {
        let v9: &[u8] = include_bytes!("../testdata/bandit-v9.bin");
        assert_eq!(
            (v9.len(), crc32fast::hash(v9), fnv1a64(v9)),
            (8794, 0xebf6_7b8d, 0xceff_a4b8_085e_d6a3)
        );
        let plan = golden_plan();
        let loaded = loads_and_continues_as_it_would_have(v9, 9, plan);
        assert_eq!(loaded.config().plan.thompson_gripper_flip_prob, 0.0);
    }

    /// `rust/testdata/bandit-v8.bin` is the golden learner with `joint_plan`,
    /// `execute_tail` and `carry_tail_episodes` on, `whole_return_after` 0.5 and
    /// `whole_return_weight` 0.25 as the version-8 engine wrote it (commit 26e5f1f; its
    /// golden test pinned the same length, CRC-32 and FNV-1a): it loads with
    /// `gripper_flip_starts` off and plans and learns as it did.
    #[test]
    fn version_8_learners_load_and_continue_as_they_would_have() {
        let v8: &[u8] = include_bytes!("../testdata/bandit-v8.bin");
        assert_eq!(
            (v8.len(), crc32fast::hash(v8), fnv1a64(v8)),
            (8793, 0xc753_97e8, 0xb684_bb60_a6d2_308c)
        );
        let plan = golden_plan();
        let loaded = loads_and_continues_as_it_would_have(v8, 8, plan);
        assert!(!loaded.config().plan.gripper_flip_starts);
    }

    /// `rust/testdata/bandit-v7.bin` is the golden learner with `joint_plan`,
    /// `execute_tail` and `carry_tail_episodes` on and `whole_return_after` 0.5 as the
    /// version-7 engine wrote it (commit e338b8f; its golden test pinned the same length,
    /// CRC-32 and FNV-1a): it loads with `whole_return_weight` 0 and plans and learns as it
    /// did.
    #[test]
    fn version_7_learners_load_and_continue_as_they_would_have() {
        let v7: &[u8] = include_bytes!("../testdata/bandit-v7.bin");
        assert_eq!(
            (v7.len(), crc32fast::hash(v7), fnv1a64(v7)),
            (8785, 0xd45d_8795, 0xafac_5da6_9f17_58c8)
        );
        let plan = PlanConfig {
            joint_plan: true,
            execute_tail: true,
            carry_tail_episodes: true,
            whole_return_after: 0.5,
            ..PlanConfig::default()
        };
        let loaded = loads_and_continues_as_it_would_have(v7, 7, plan);
        assert_eq!(loaded.config().plan.whole_return_weight, 0.0);
    }

    /// `rust/testdata/bandit-v4.bin` is the golden learner with `joint_plan`,
    /// `execute_tail` and `carry_tail_episodes` on as the version-4 engine wrote it (commit
    /// 0ef52fc; its golden test pinned the same length and CRC-32): it loads with
    /// `learn_on_prefix` off and plans and learns as it did.
    #[test]
    fn version_4_learners_load_and_continue_as_they_would_have() {
        let v4: &[u8] = include_bytes!("../testdata/bandit-v4.bin");
        assert_eq!((v4.len(), crc32fast::hash(v4)), (8743, 0x44d2_c65b));
        let plan = PlanConfig {
            joint_plan: true,
            execute_tail: true,
            carry_tail_episodes: true,
            ..PlanConfig::default()
        };
        loads_and_continues_as_it_would_have(v4, 4, plan);
    }

    /// `rust/testdata/bandit-v5.bin` is the golden learner with `joint_plan`,
    /// `execute_tail` and `carry_tail_episodes` on as the version-5 engine wrote it (commit
    /// 4dd31d3; its golden test pinned the same length, CRC-32 and FNV-1a): it loads with
    /// `whole_return_after` 1 (the prefix return to the end of each phase) and plans and
    /// learns as it did.
    #[test]
    fn version_5_learners_load_and_continue_as_they_would_have() {
        let v5: &[u8] = include_bytes!("../testdata/bandit-v5.bin");
        assert_eq!(
            (v5.len(), crc32fast::hash(v5), fnv1a64(v5)),
            (8776, 0xdaae_edcc, 0xd861_ff7e_62cb_4de8)
        );
        let plan = PlanConfig {
            joint_plan: true,
            execute_tail: true,
            carry_tail_episodes: true,
            ..PlanConfig::default()
        };
        let loaded = loads_and_continues_as_it_would_have(v5, 5, plan);
        assert_eq!(loaded.config().plan.whole_return_after, 1.0);
    }

    /// `rust/testdata/bandit-v6.bin` is the golden learner with `joint_plan`,
    /// `execute_tail` and `carry_tail_episodes` on and `whole_return_after` 0.5 as the
    /// version-6 engine wrote it (commit c46877a; its golden test pinned the same length,
    /// CRC-32 and FNV-1a): it loads with `carried_skips_random` off and plans and learns as
    /// it did.
    #[test]
    fn version_6_learners_load_and_continue_as_they_would_have() {
        let v6: &[u8] = include_bytes!("../testdata/bandit-v6.bin");
        assert_eq!(
            (v6.len(), crc32fast::hash(v6), fnv1a64(v6)),
            (8784, 0x0739_3c89, 0xc21e_5ff0_0cb9_89e9)
        );
        let plan = PlanConfig {
            joint_plan: true,
            execute_tail: true,
            carry_tail_episodes: true,
            whole_return_after: 0.5,
            ..PlanConfig::default()
        };
        let loaded = loads_and_continues_as_it_would_have(v6, 6, plan);
        assert!(!loaded.config().plan.carried_skips_random);
    }

    /// A learner with `learn_on_prefix` saves its datasets' later returns: it loads as it
    /// was, and a stored later-return count that does not match the configuration is
    /// refused.
    #[test]
    fn later_returns_round_trip_and_are_checked() {
        let plan = PlanConfig {
            joint_plan: true,
            execute_tail: true,
            carry_tail_episodes: true,
            learn_on_prefix: true,
            whole_return_after: 1.0,
            carried_skips_random: false,
            whole_return_weight: 0.0,
            gripper_flip_starts: false,
            thompson_gripper_flip_prob: 0.0,
            thompson_gripper_flip_myopic: false,
            thompson_gripper_sides: false,
            thompson_gripper_flip_untried: false,
            thompson_gripper_flip_until_worse: false,
            thompson_gripper_flip_last: false,
            noise_last_only: false,
        };
        let mut b = SequentialBandit::new(golden_config(plan)).unwrap();
        for e in 0..4 {
            let c = [0.1 * e as f64, 0.05];
            let p = b.plan(&c, true).unwrap();
            b.observe_returns(
                &c,
                &p.trajectory,
                Returns::Segments(&[0.5, e as f64]),
                Interrupt::NEVER,
            )
            .unwrap();
        }
        // Targets: the first segment, scaled by 0.5; later: both segments, scaled.
        assert_eq!(b.datasets[0].y, vec![0.25; 4]);
        assert_eq!(b.datasets[0].later, vec![0.25, 0.75, 1.25, 1.75]);
        let bytes = b.to_bytes().unwrap();
        assert_eq!(SequentialBandit::from_bytes(&bytes).unwrap(), b);
        let mut bad = b.clone();
        bad.datasets[0].later_dim = 0;
        bad.datasets[0].later.clear();
        let err = SequentialBandit::from_bytes(&bad.to_bytes().unwrap()).unwrap_err();
        assert!(err.to_string().contains("waypoint 0's dataset"), "{err}");
    }

    /// `rust/testdata/bandit-v1.bin` is the golden learner as the version-1 engine wrote it
    /// (length 8464, CRC-32 0x19f6463e; bandit.rs of commit 09a6220 wrote the same bytes).
    #[test]
    fn version_1_learners_load_and_continue_as_they_would_have() {
        let v1: &[u8] = include_bytes!("../testdata/bandit-v1.bin");
        assert_eq!((v1.len(), crc32fast::hash(v1)), (8464, 0x19f6_463e));
        loads_and_continues_as_it_would_have(v1, 1, PlanConfig::default());
        assert_eq!(
            SequentialBandit::from_bytes(v1)
                .unwrap()
                .config()
                .ensemble
                .prior_scale,
            0.0
        );
    }

    /// `rust/testdata/bandit-v3.bin` is the golden learner with `joint_plan` on as the
    /// version-3 engine wrote it (commit 4ab9e92; its golden test pinned the same length
    /// and CRC-32): it loads with `execute_tail` off and plans and learns as it did.
    #[test]
    fn version_3_learners_load_and_continue_as_they_would_have() {
        let v3: &[u8] = include_bytes!("../testdata/bandit-v3.bin");
        assert_eq!((v3.len(), crc32fast::hash(v3)), (8525, 0x6d6f_2cde));
        let plan = PlanConfig {
            joint_plan: true,
            ..PlanConfig::default()
        };
        loads_and_continues_as_it_would_have(v3, 3, plan);
    }

    /// `rust/testdata/bandit-v2.bin` is the golden learner as the version-2 engine wrote it
    /// (commit 05b5904; its golden test pinned the same length and CRC-32).
    #[test]
    fn version_2_learners_load_and_continue_as_they_would_have() {
        let v2: &[u8] = include_bytes!("../testdata/bandit-v2.bin");
        assert_eq!((v2.len(), crc32fast::hash(v2)), (8524, 0xa57b_9a31));
        loads_and_continues_as_it_would_have(v2, 2, PlanConfig::default());
    }
}
