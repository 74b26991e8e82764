//! The learner's settings: [`Settings`], what a user chooses (the one home of every
//! setting's default, documentation and Python name), and [`BanditConfig`], what the learner
//! runs on — the bounds plus the settings in the engine's shapes — built from them by
//! [`BanditConfig::from_settings`] and checked by [`BanditConfig::validate`].
//!
//! `BanditConfig` is part of the saved state (see [`super::state`]): bincode writes its
//! fields in declaration order without names, so their order and types are the byte format.
//! `Settings` is never saved; it is what the Python constructor's keyword arguments are
//! deserialised into, and what `default_settings()` and `config()` serialise.

use std::fmt;

use serde::de::{self, Deserializer, SeqAccess, Unexpected, Visitor};
use serde::{Deserialize, Serialize};

use crate::ensemble::EnsembleConfig;
use crate::error::{check_finite, invalid, Result};
use crate::limits::{self, at_most, check_memory, ensemble_bytes};
use crate::maximize::MaximizeConfig;

/// Interactions spent on each waypoint: one count for every waypoint, or one per waypoint.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(untagged)]
pub enum Episodes {
    /// The same count for every waypoint.
    Each(usize),
    /// One count per waypoint (T entries).
    PerWaypoint(Vec<usize>),
}

impl Episodes {
    /// The count of each of `num_waypoints` waypoints (a list is taken as given; validation
    /// checks its length).
    pub fn per_waypoint(&self, num_waypoints: usize) -> Vec<usize> {
        match self {
            Episodes::Each(n) => vec![*n; num_waypoints],
            Episodes::PerWaypoint(v) => v.clone(),
        }
    }
}

/// An int, a sequence of ints, or None (the default). Written by hand rather than derived
/// (`untagged`) so that a wrong value says what is expected and which entry is at fault.
impl<'de> Deserialize<'de> for Episodes {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        struct EpisodesVisitor;

        impl<'de> Visitor<'de> for EpisodesVisitor {
            type Value = Episodes;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an int or a list of ints (one per waypoint)")
            }

            fn visit_u64<E: de::Error>(self, v: u64) -> std::result::Result<Episodes, E> {
                usize::try_from(v)
                    .map(Episodes::Each)
                    .map_err(|_| E::invalid_value(Unexpected::Unsigned(v), &self))
            }

            fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<Episodes, E> {
                match u64::try_from(v) {
                    Ok(v) => self.visit_u64(v),
                    Err(_) => Err(E::invalid_value(Unexpected::Signed(v), &self)),
                }
            }

            fn visit_unit<E: de::Error>(self) -> std::result::Result<Episodes, E> {
                Ok(Settings::default().episodes_per_waypoint)
            }

            fn visit_none<E: de::Error>(self) -> std::result::Result<Episodes, E> {
                self.visit_unit()
            }

            fn visit_seq<A: SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> std::result::Result<Episodes, A::Error> {
                let mut counts = Vec::with_capacity(seq.size_hint().unwrap_or(0));
                while let Some(n) = seq.next_element::<usize>()? {
                    counts.push(n);
                }
                Ok(Episodes::PerWaypoint(counts))
            }
        }

        deserializer.deserialize_any(EpisodesVisitor)
    }
}

/// A `bool` that must be one: deserialisers that read any value's truth (Python's) would
/// otherwise turn `"no"` into `true`.
fn strict_bool<'de, D: Deserializer<'de>>(deserializer: D) -> std::result::Result<bool, D::Error> {
    struct BoolVisitor;

    impl Visitor<'_> for BoolVisitor {
        type Value = bool;

        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("True or False")
        }

        fn visit_bool<E: de::Error>(self, v: bool) -> std::result::Result<bool, E> {
            Ok(v)
        }
    }

    deserializer.deserialize_any(BoolVisitor)
}

/// Every setting of the learner other than its bounds, flat, under the names the Python
/// constructor takes. [`Settings::paper`] is the authors' set-up (their code, Lift):
/// N = 10 members of 2×128, 200 interactions per waypoint — 75 random, Thompson sampling
/// until 100, the mean with noise until 175, the mean afterwards — 100 Adam steps on
/// minibatches of 30 after each, 5 maximiser starts. [`Settings::default`] is this
/// package's method, whose values fill in missing fields; unknown ones are an error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    /// T, the number of waypoints.
    pub num_waypoints: usize,
    /// Interactions spent on each waypoint: one count for all, or T counts.
    pub episodes_per_waypoint: Episodes,
    /// Interactions (counted within a waypoint) below this use a uniform random waypoint.
    pub random_episodes: usize,
    /// Interactions below this (and at or above `random_episodes`) use Thompson sampling.
    pub thompson_episodes: usize,
    /// Interactions in `[thompson_episodes, noise_episodes)` use the ensemble mean plus
    /// exploration noise; later ones use the ensemble mean alone.
    pub noise_episodes: usize,
    /// Members N of each waypoint's reward-model ensemble.
    pub n_members: usize,
    /// Width of each hidden layer of a member.
    pub hidden: Vec<usize>,
    /// Adam learning rate (the networks compute in float32: it is rounded to one).
    pub lr: f64,
    /// Minibatch size each member draws per Adam step.
    pub batch_size: usize,
    /// Scale of each member's randomised prior function, in units of the (standardised)
    /// targets; 0: none (see the engine's `EnsembleConfig::prior_scale`).
    pub prior_scale: f64,
    /// Adam steps per member after each interaction.
    pub train_steps: usize,
    /// Training starts once the dataset holds more than this many samples.
    pub min_samples: usize,
    /// Starts of the maximiser: the best waypoint seen so far plus `n_starts - 1` Gaussian
    /// perturbations of it.
    pub n_starts: usize,
    /// Extra uniformly random starts on top of `n_starts`.
    pub random_starts: usize,
    /// σ of the start perturbations, in normalised box units ([-1, 1] per coordinate).
    pub start_sigma: f64,
    /// The maximiser's iteration limit per start.
    pub max_iter: usize,
    /// The maximiser stops when an iteration improves the objective by less than
    /// `ftol · max(1, |f|)`.
    pub ftol: f64,
    /// Probability that exploration noise is added to the non-gripper coordinates.
    pub noise_prob: f64,
    /// σ of that noise, in normalised box units.
    pub noise_sigma: f64,
    /// Coordinate of the waypoint that commands the gripper (its sign opens or closes), if
    /// any.
    pub gripper_index: Option<usize>,
    /// Probability that exploration flips the gripper command's sign.
    pub gripper_flip_prob: f64,
    /// Probability per interaction that one random member is re-initialised …
    pub reset_prob: f64,
    /// … while fewer than this many interactions of the waypoint have been observed.
    pub reset_until: usize,
    /// Returns are multiplied by this before they become training targets.
    pub return_scale: f64,
    /// Standardise each waypoint's targets by the mean and standard deviation of its
    /// dataset, recomputed at every training round (argmaxes do not change; networks with
    /// Adam at lr 1e-3 fit returns in the hundreds poorly without it).
    #[serde(deserialize_with = "strict_bool")]
    pub normalize_returns: bool,
    /// Plan the whole trajectory on one model instead of one waypoint at a time: each
    /// waypoint's ensemble sees every waypoint before it, so the one learned last predicts
    /// the return of the whole prefix as a function of all its waypoints. With this, the
    /// frozen waypoints are re-chosen together on the last frozen ensemble's mean, the
    /// sampled member of Thompson sampling chooses the whole trajectory so far (not only
    /// its last waypoint), and greedy plans maximise the last ensemble's mean over the
    /// whole trajectory — each maximisation started from Algorithm 1's one-at-a-time plan
    /// and the best trajectory seen. Earlier waypoints are then chosen for the return of
    /// what follows them, not only of their own prefix (look-ahead).
    #[serde(deserialize_with = "strict_bool")]
    pub joint_plan: bool,
    /// While a waypoint other than the last is learned, plan the whole trajectory anyway:
    /// the waypoints not learned yet at the centre of their box (for a `WaypointEnv` with
    /// frames, each one at its frame's anchor: the object, the goal) with the gripper
    /// command of the waypoint being learned, so that the episode runs to its end and
    /// waypoint i is learned on the return of a whole trajectory — what it makes possible
    /// after it — not on the return of its prefix alone. The reward model of waypoint i
    /// still takes the waypoints up to i (the rest is a function of the context).
    #[serde(deserialize_with = "strict_bool")]
    pub execute_tail: bool,
    /// With `execute_tail`: a waypoint's dataset starts with the episodes of the waypoint
    /// before it, each extended by the tail waypoint it executed (the centre of the box,
    /// the gripper held) — they are samples of the new waypoint's reward model too, so its
    /// phase starts from what the last one found instead of from nothing. Its ensemble is
    /// trained on them when the phase starts, and the phase skips `random_episodes`: it
    /// samples the posterior from its first interaction (with `learn_on_prefix`, which
    /// carries each episode with its return up to the new waypoint, only if
    /// `carried_skips_random`: it keeps the random episodes otherwise).
    #[serde(deserialize_with = "strict_bool")]
    pub carry_tail_episodes: bool,
    /// With `execute_tail`: a waypoint other than the last is still learned on the return
    /// of its own prefix (the segments up to it, Algorithm 1's target), though the whole
    /// trajectory runs; what the rest of the episode earned is kept for the later
    /// waypoints. With `carry_tail_episodes`, every episode of an earlier waypoint then
    /// joins waypoint j's dataset with its return up to waypoint j (the whole return at the
    /// last), and the carried phase keeps its random episodes (the carried rows never
    /// varied its own waypoint) unless `carried_skips_random`. Its observations need the return of each executed segment
    /// (`observe` with a sequence of returns). No effect without `execute_tail`: every
    /// waypoint is then learned on its prefix anyway.
    #[serde(deserialize_with = "strict_bool")]
    pub learn_on_prefix: bool,
    /// With `learn_on_prefix` and `carry_tail_episodes`: once a waypoint other than the last
    /// has observed this fraction of its episodes, its reward models are trained on the
    /// return of the whole trajectory instead of its prefix's for the rest of its phase
    /// (every row already keeps that return as its last later return). The prefix return
    /// finds the waypoint where it scores the waypoint's own progress; the whole return then
    /// moves it to where the later waypoints can earn the most (look-ahead), and scores it
    /// where the prefix earns the same everywhere (a reward for the object's distance to its
    /// goal only). In [0, 1]: 1 keeps the prefix return to the end of the phase, 0 learns on
    /// the whole return from the start.
    pub whole_return_after: f64,
    /// With `learn_on_prefix` and `carry_tail_episodes`: a waypoint after the first trains
    /// on its carried rows when its phase starts and samples its posterior from its first
    /// interaction, skipping `random_episodes`, as it does without `learn_on_prefix`. Every
    /// carried row ran this waypoint at its anchor (the centre of its box), where the tail
    /// already earned what the earlier phase found; uniform waypoints would spend
    /// `random_episodes` interactions away from it, and Thompson sampling starts its
    /// maximisations from the best row seen instead.
    #[serde(deserialize_with = "strict_bool")]
    pub carried_skips_random: bool,
    /// With `learn_on_prefix` and `carry_tail_episodes`: a waypoint other than the last
    /// learns `(1 - w) · prefix return + w · whole return` (until `whole_return_after`,
    /// from which it learns the whole return). The targets are standardised, so where the
    /// prefix earns the same everywhere (a reward for the object's distance to its goal
    /// only) any `w > 0` ranks the waypoints by the whole return from the first episode on,
    /// while where the prefix return varies, the tail's return (what the later waypoints,
    /// still at their anchors, earned after it) counts with weight `w`. In [0, 1]: 0 is the
    /// prefix return alone, 1 the whole return.
    pub whole_return_weight: f64,
    /// Every maximisation also starts from its first start (the best waypoint seen; a joint
    /// plan: the one-at-a-time plan, once per waypoint) with the gripper command flipped
    /// (needs `gripper_index`). The gripper's sign is a discrete choice that a local
    /// maximiser started on one side of it does not cross: a waypoint whose best sample so
    /// far leaves the gripper open is otherwise never maximised closed, however well the
    /// model would score it.
    #[serde(deserialize_with = "strict_bool")]
    pub gripper_flip_starts: bool,
    /// Probability that a Thompson-sampling interaction flips the gripper command of the
    /// waypoint it learns (its sign in workspace units; the tail holds the flipped
    /// command; needs `gripper_index`). The authors flip it in their mean-plus-noise phase
    /// only (`gripper_flip_prob`), which the default has none of. Where a grasp earns
    /// within its own segment what an open hand earns (`benchmarks/gripper_myopia.py`),
    /// the sampled member has no reason to try the other sign, and the episodes a later
    /// waypoint's model starts from never held the object.
    pub thompson_gripper_flip_prob: f64,
    /// Draws `thompson_gripper_flip_prob`'s flip only where the waypoint's target is
    /// myopic: with that probability times the share of the prefix return in what the
    /// waypoint learns (`1 - w` under `whole_return_weight` w; none once
    /// `whole_return_after` switches it to the whole return, none for the last waypoint,
    /// whose target is the whole return already). A grasp that pays only after the
    /// waypoint's own segment is invisible only to a prefix target; where the target sees
    /// the whole trajectory, the sampled member weighs the gripper itself, and a flip only
    /// spends an episode.
    #[serde(deserialize_with = "strict_bool")]
    pub thompson_gripper_flip_myopic: bool,
    /// Counts the gripper's sign as a discrete arm of the Thompson plan (needs
    /// `gripper_index` and a gripper box on both sides of 0): the sampled member's waypoint
    /// is maximised twice, once with the gripper command held on each side of 0 (the same
    /// starts, each mirrored onto its side), and the plan takes the side the member scores
    /// higher. A local maximiser does not cross the sign, so without it the member is
    /// asked only about the side its starts lie on; with it the posterior itself chooses
    /// the gripper, and where its members disagree about a sign no data has scored, some
    /// of them try it. No random draw is added. With `joint_plan` (on in the default) and a
    /// waypoint after the first, the member then re-chooses the whole trajectory, started
    /// from this plan among its usual starts (the best trajectory seen, perturbed and
    /// random ones) by a local maximisation that again does not cross the sign: the sides
    /// choose the first waypoint's gripper, and a later waypoint's only through the start
    /// they give that maximisation.
    #[serde(deserialize_with = "strict_bool")]
    pub thompson_gripper_sides: bool,
    /// Keeps `thompson_gripper_flip_prob`'s flip (drawn as without it) only where the
    /// waypoint's dataset holds no row with the other gripper sign near the planned
    /// waypoint: within 0.1 of it (normalised units, a twentieth of the box's width) in
    /// every other coordinate of the waypoint. A flip asks what the same place earns with
    /// the hand the other way; once some episode has answered, the models know, and a
    /// further flip there only spends an episode.
    #[serde(deserialize_with = "strict_bool")]
    pub thompson_gripper_flip_untried: bool,
    /// Keeps `thompson_gripper_flip_prob`'s flip (drawn as without it) until the episodes
    /// near the planned waypoint have shown the other gripper sign worse there: it is
    /// dropped once at least 3 rows of the flipped sign lie within 0.1 of the waypoint
    /// (normalised units, in every other coordinate) and their mean whole return is no
    /// higher than that of the rows of the plan's own sign there (or no such row exists).
    /// The whole return, not the prefix target, because a flip is drawn for what a grasp
    /// earns after the waypoint's own segment. Unlike `thompson_gripper_flip_untried`, one
    /// try does not end the flips at a place: a grasp that pays keeps being tried until the
    /// models take it up.
    #[serde(deserialize_with = "strict_bool")]
    pub thompson_gripper_flip_until_worse: bool,
    /// With `thompson_gripper_flip_myopic`, the last waypoint flips too, at the full
    /// `thompson_gripper_flip_prob` (and under `thompson_gripper_flip_until_worse`'s gate,
    /// where that is on); every earlier waypoint flips as `thompson_gripper_flip_myopic`
    /// says. The last waypoint learns the whole return, so no myopia hides a grasp there;
    /// but where the task ends by letting go (a stack, a placement), the release is the
    /// last waypoint's gripper sign, and nothing else in its phase tries the other sign at
    /// a good place on purpose. Without `thompson_gripper_flip_myopic` every waypoint flips
    /// at the full probability already, and this setting changes nothing.
    #[serde(deserialize_with = "strict_bool")]
    pub thompson_gripper_flip_last: bool,
    /// The mean-plus-noise phase (`[thompson_episodes, noise_episodes)`) on the last
    /// waypoint alone: every earlier waypoint samples its posterior until `noise_episodes`
    /// instead, and the last one runs the schedule as written. The paper's local search
    /// around the mean perturbs the position and flips the gripper (`noise_prob`,
    /// `noise_sigma`, `gripper_flip_prob`); on the last waypoint it searches around the
    /// release (a stack, a placement) without taking Thompson episodes from the earlier
    /// waypoints. Changes nothing where `noise_episodes <= thompson_episodes`.
    #[serde(deserialize_with = "strict_bool")]
    pub noise_last_only: bool,
    /// Seed of every random choice the learner makes.
    pub seed: u64,
}

/// The learners a user can name, each a set of defaults for [`Settings`]: `"default"` (this
/// package's) and `"paper"` (Algorithm 1 with the authors' schedule, unchanged).
pub const METHODS: [&str; 2] = ["default", "paper"];

impl Default for Settings {
    /// The `"default"` method: the authors' set-up ([`Settings::paper`]) with four
    /// changes, each measured one at a time on five Meta-World tasks
    /// (`benchmarks/ablation.py`; README "The default learner and the paper's"): the
    /// posterior is sampled for most of each waypoint's budget (30 random interactions of
    /// 200, then Thompson sampling until 180, no mean-plus-noise phase, the mean for the
    /// last 20); every member carries a randomised prior function of scale 3 (in
    /// standardised-return units: away from the data the members disagree by about three
    /// standard deviations of the returns seen), so the ensemble keeps disagreeing where it
    /// has no data instead of collapsing after a few dozen interactions (scale 1 was the
    /// first value measured; 3 escapes the local optima it left on drawer-open and push,
    /// README "The default learner and the paper's"); and plans are made over the
    /// whole trajectory on the latest ensemble (`joint_plan`), so an earlier waypoint is
    /// chosen for what the later ones can earn after it; and the whole trajectory runs in
    /// every episode (`execute_tail`), each waypoint still learned on the return of its own
    /// prefix (`learn_on_prefix`), every episode carried to the later waypoints' datasets
    /// with its return up to each of them (`carry_tail_episodes`), so the whole-trajectory
    /// model starts from every episode run so far (README "The default learner and the
    /// paper's"). Since then, every waypoint but the last learns the whole return for
    /// the second half of its phase (`whole_return_after` 0.5), a carried phase samples
    /// its posterior from its first interaction (`carried_skips_random`), and a fifth of
    /// the Thompson plans flip the gripper where the target is still the prefix return,
    /// until the episodes near a place show the flipped side no better
    /// (`thompson_gripper_flip_prob` 0.2, `thompson_gripper_flip_myopic`,
    /// `thompson_gripper_flip_until_worse`; docs/learner-development.md, "The fifth change").
    fn default() -> Self {
        Self {
            random_episodes: 30,
            thompson_episodes: 180,
            noise_episodes: 180,
            prior_scale: 3.0,
            joint_plan: true,
            execute_tail: true,
            carry_tail_episodes: true,
            learn_on_prefix: true,
            whole_return_after: 0.5,
            carried_skips_random: true,
            thompson_gripper_flip_prob: 0.2,
            thompson_gripper_flip_myopic: true,
            thompson_gripper_flip_until_worse: true,
            ..Self::paper()
        }
    }
}

impl Settings {
    /// The defaults of a named method ([`METHODS`]).
    pub fn for_method(method: &str) -> Result<Self> {
        match method {
            "default" => Ok(Self::default()),
            "paper" => Ok(Self::paper()),
            other => Err(invalid(
                "method",
                format!("expected one of {METHODS:?}, got {other:?}"),
            )),
        }
    }

    /// The authors' set-up, as their code runs it. The schedule and planner defaults are
    /// written here; the reward models' and the maximiser's come from their own components
    /// ([`EnsembleConfig::default`], [`MaximizeConfig::default`]).
    pub fn paper() -> Self {
        let ensemble = EnsembleConfig::default();
        let maximize = MaximizeConfig::default();
        Self {
            num_waypoints: 2,
            episodes_per_waypoint: Episodes::Each(200),
            random_episodes: 75,
            thompson_episodes: 100,
            noise_episodes: 175,
            n_members: ensemble.n_members,
            hidden: ensemble.hidden,
            // The f32 learning rate as the decimal it was written as (1e-3, not
            // 0.0010000000474974513): Display prints the shortest text that reads back as
            // the same f32, and that text read as f64 is the value a user would type.
            lr: ensemble
                .lr
                .to_string()
                .parse()
                .unwrap_or(f64::from(ensemble.lr)),
            batch_size: ensemble.batch_size,
            prior_scale: f64::from(ensemble.prior_scale),
            train_steps: 100,
            min_samples: 30,
            n_starts: 5,
            random_starts: 0,
            start_sigma: 0.2,
            max_iter: maximize.max_iter,
            ftol: maximize.ftol,
            noise_prob: 0.5,
            noise_sigma: 0.1,
            gripper_index: None,
            gripper_flip_prob: 0.5,
            reset_prob: 0.05,
            reset_until: 100,
            return_scale: 1.0,
            normalize_returns: true,
            joint_plan: false,
            execute_tail: false,
            carry_tail_episodes: false,
            learn_on_prefix: false,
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
            seed: 0,
        }
    }
}

/// The known bounds of the learner's inputs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bounds {
    /// Bounds of the context (each `low <= high`; equal bounds mark a constant entry).
    pub context_low: Vec<f64>,
    pub context_high: Vec<f64>,
    /// The waypoint box (each `low < high`).
    pub waypoint_low: Vec<f64>,
    pub waypoint_high: Vec<f64>,
}

/// What the learner runs on: the [`Bounds`] and the [`Settings`], the ensemble's and the
/// maximiser's gathered into their own configurations. Each setting means what its
/// namesake in [`Settings`] documents. Built by [`BanditConfig::from_settings`]; the field
/// order and types are the saved byte format (see the module doc).
///
/// Generic over the reward models' and the planner's configurations only so that an older
/// saved format (whose `EnsembleConfig` had fewer fields, and which had no [`PlanConfig`]:
/// `()` takes no bytes) can be read as `BanditConfig<v1::EnsembleConfig, ()>` and upgraded
/// ([`BanditConfig::upgrade`]); everything else uses the defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BanditConfig<E = EnsembleConfig, P = PlanConfig> {
    /// See [`Bounds`].
    pub context_low: Vec<f64>,
    pub context_high: Vec<f64>,
    pub waypoint_low: Vec<f64>,
    pub waypoint_high: Vec<f64>,
    pub num_waypoints: usize,
    /// One count per waypoint (T entries).
    pub episodes_per_waypoint: Vec<usize>,
    pub random_episodes: usize,
    pub thompson_episodes: usize,
    pub noise_episodes: usize,
    /// The reward models: `n_members`, `hidden`, `lr` and `batch_size` from the settings,
    /// the rest [`EnsembleConfig::default`].
    pub ensemble: E,
    pub train_steps: usize,
    pub min_samples: usize,
    pub n_starts: usize,
    pub random_starts: usize,
    pub start_sigma: f64,
    /// The maximiser: `max_iter` and `ftol` from the settings, the rest
    /// [`MaximizeConfig::default`].
    pub maximize: MaximizeConfig,
    pub noise_prob: f64,
    pub noise_sigma: f64,
    pub gripper_index: Option<usize>,
    pub gripper_flip_prob: f64,
    pub reset_prob: f64,
    pub reset_until: usize,
    pub return_scale: f64,
    pub normalize_returns: bool,
    pub seed: u64,
    /// The planner's settings (from state format 3; each format since appended its own:
    /// [`PlanConfigPrefix`]).
    pub plan: P,
}

/// How plans use the frozen waypoints' ensembles and what they execute (see the namesakes
/// in [`Settings`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanConfig {
    pub joint_plan: bool,
    /// Added in state format 4, as is the next.
    pub execute_tail: bool,
    pub carry_tail_episodes: bool,
    /// Added in state format 5.
    pub learn_on_prefix: bool,
    /// Added in state format 6.
    pub whole_return_after: f64,
    /// Added in state format 7.
    pub carried_skips_random: bool,
    /// Added in state format 8.
    pub whole_return_weight: f64,
    /// Added in state format 9.
    pub gripper_flip_starts: bool,
    /// Added in state format 10.
    pub thompson_gripper_flip_prob: f64,
    /// Added in state format 11.
    pub thompson_gripper_flip_myopic: bool,
    /// Added in state format 12.
    pub thompson_gripper_sides: bool,
    /// Added in state format 13.
    pub thompson_gripper_flip_untried: bool,
    /// Added in state format 14.
    pub thompson_gripper_flip_until_worse: bool,
    /// Added in state format 15.
    pub thompson_gripper_flip_last: bool,
    /// Added in state format 16.
    pub noise_last_only: bool,
}

impl Default for PlanConfig {
    /// The paper's planner: one waypoint at a time, each learned on its prefix.
    fn default() -> Self {
        Self {
            joint_plan: false,
            execute_tail: false,
            carry_tail_episodes: false,
            learn_on_prefix: false,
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
        }
    }
}

impl PlanConfig {
    /// Whether a waypoint after the first starts its phase trained on its carried rows and
    /// samples its posterior at once (no random episodes): with the carried tail, always
    /// without `learn_on_prefix`, and with it where `carried_skips_random` says so.
    pub fn carried_starts_trained(&self) -> bool {
        self.execute_tail
            && self.carry_tail_episodes
            && (!self.learn_on_prefix || self.carried_skips_random)
    }
}

/// Lists the fields of [`PlanConfig`] in declaration order (the byte format's order) once,
/// for [`PlanConfigPrefix`]'s reader; the exhaustive pattern makes a field added to
/// `PlanConfig` but not here a compile error.
macro_rules! plan_fields {
    ($reader:ident) => {
        $reader!(
            joint_plan,
            execute_tail,
            carry_tail_episodes,
            learn_on_prefix,
            whole_return_after,
            carried_skips_random,
            whole_return_weight,
            gripper_flip_starts,
            thompson_gripper_flip_prob,
            thompson_gripper_flip_myopic,
            thompson_gripper_sides,
            thompson_gripper_flip_untried,
            thompson_gripper_flip_until_worse,
            thompson_gripper_flip_last,
            noise_last_only
        )
    };
}

/// [`PlanConfig`] as an older state format stored it: its first `FIELDS` fields (every
/// format since 3 appended its new settings at the end), the later ones read as
/// [`PlanConfig::default`]'s, the paper's planner, whose value of each setting is the
/// behaviour of the engines before it existed (the format history in [`super::state`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanConfigPrefix<const FIELDS: usize>(pub PlanConfig);

impl<'de, const FIELDS: usize> Deserialize<'de> for PlanConfigPrefix<FIELDS> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        struct PrefixVisitor<const N: usize>;

        impl<'de, const N: usize> Visitor<'de> for PrefixVisitor<N> {
            type Value = PlanConfigPrefix<N>;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "the first {N} fields of a planner configuration")
            }

            fn visit_seq<A: SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> std::result::Result<Self::Value, A::Error> {
                let mut plan = PlanConfig::default();
                let mut read = 0;
                macro_rules! read_fields {
                    ($($name:ident),*) => {
                        let PlanConfig { $($name: _),* } = plan;
                        $(
                            if read < N {
                                plan.$name = seq
                                    .next_element()?
                                    .ok_or_else(|| de::Error::invalid_length(read, &self))?;
                                read += 1;
                            }
                        )*
                    };
                }
                plan_fields!(read_fields);
                if read < N {
                    return Err(de::Error::invalid_length(read, &self));
                }
                Ok(PlanConfigPrefix(plan))
            }
        }

        deserializer.deserialize_tuple(FIELDS, PrefixVisitor::<FIELDS>)
    }
}

impl<E, P> BanditConfig<E, P> {
    /// The same configuration with its reward models' configuration mapped by `f` and the
    /// planner's replaced by `plan` (how older formats are read).
    pub fn upgrade<F, Q>(self, f: impl FnOnce(E) -> F, plan: Q) -> BanditConfig<F, Q> {
        let Self {
            context_low,
            context_high,
            waypoint_low,
            waypoint_high,
            num_waypoints,
            episodes_per_waypoint,
            random_episodes,
            thompson_episodes,
            noise_episodes,
            ensemble,
            train_steps,
            min_samples,
            n_starts,
            random_starts,
            start_sigma,
            maximize,
            noise_prob,
            noise_sigma,
            gripper_index,
            gripper_flip_prob,
            reset_prob,
            reset_until,
            return_scale,
            normalize_returns,
            seed,
            plan: _,
        } = self;
        BanditConfig {
            context_low,
            context_high,
            waypoint_low,
            waypoint_high,
            num_waypoints,
            episodes_per_waypoint,
            random_episodes,
            thompson_episodes,
            noise_episodes,
            ensemble: f(ensemble),
            train_steps,
            min_samples,
            n_starts,
            random_starts,
            start_sigma,
            maximize,
            noise_prob,
            noise_sigma,
            gripper_index,
            gripper_flip_prob,
            reset_prob,
            reset_until,
            return_scale,
            normalize_returns,
            seed,
            plan,
        }
    }
}

impl BanditConfig {
    /// The bounds with the default [`Settings`] for `num_waypoints` waypoints.
    pub fn new(
        context_low: Vec<f64>,
        context_high: Vec<f64>,
        waypoint_low: Vec<f64>,
        waypoint_high: Vec<f64>,
        num_waypoints: usize,
    ) -> Self {
        Self::from_settings(
            Bounds {
                context_low,
                context_high,
                waypoint_low,
                waypoint_high,
            },
            Settings {
                num_waypoints,
                ..Settings::default()
            },
        )
    }

    /// The configuration of `bounds` and `settings` (not yet checked: see
    /// [`BanditConfig::validate`]).
    pub fn from_settings(bounds: Bounds, settings: Settings) -> Self {
        let Bounds {
            context_low,
            context_high,
            waypoint_low,
            waypoint_high,
        } = bounds;
        // Taken apart field by field so that a new setting cannot be left out here.
        let Settings {
            num_waypoints,
            episodes_per_waypoint,
            random_episodes,
            thompson_episodes,
            noise_episodes,
            n_members,
            hidden,
            lr,
            batch_size,
            prior_scale,
            train_steps,
            min_samples,
            n_starts,
            random_starts,
            start_sigma,
            max_iter,
            ftol,
            noise_prob,
            noise_sigma,
            gripper_index,
            gripper_flip_prob,
            reset_prob,
            reset_until,
            return_scale,
            normalize_returns,
            joint_plan,
            execute_tail,
            carry_tail_episodes,
            learn_on_prefix,
            whole_return_after,
            carried_skips_random,
            whole_return_weight,
            gripper_flip_starts,
            thompson_gripper_flip_prob,
            thompson_gripper_flip_myopic,
            thompson_gripper_sides,
            thompson_gripper_flip_untried,
            thompson_gripper_flip_until_worse,
            thompson_gripper_flip_last,
            noise_last_only,
            seed,
        } = settings;
        Self {
            context_low,
            context_high,
            waypoint_low,
            waypoint_high,
            num_waypoints,
            // Never more counts than the limit allows waypoints: `validate` refuses a larger
            // `num_waypoints` before anything uses the list (10^9 waypoints must not
            // allocate 8 GB here first).
            episodes_per_waypoint: episodes_per_waypoint
                .per_waypoint(num_waypoints.min(limits::MAX_WAYPOINTS + 1)),
            random_episodes,
            thompson_episodes,
            noise_episodes,
            ensemble: EnsembleConfig {
                n_members,
                hidden,
                lr: lr as f32,
                batch_size,
                prior_scale: prior_scale as f32,
                ..EnsembleConfig::default()
            },
            train_steps,
            min_samples,
            n_starts,
            random_starts,
            start_sigma,
            maximize: MaximizeConfig {
                max_iter,
                ftol,
                ..MaximizeConfig::default()
            },
            noise_prob,
            noise_sigma,
            gripper_index,
            gripper_flip_prob,
            reset_prob,
            reset_until,
            return_scale,
            normalize_returns,
            seed,
            plan: PlanConfig {
                joint_plan,
                execute_tail,
                carry_tail_episodes,
                learn_on_prefix,
                whole_return_after,
                carried_skips_random,
                whole_return_weight,
                gripper_flip_starts,
                thompson_gripper_flip_prob,
                thompson_gripper_flip_myopic,
                thompson_gripper_sides,
                thompson_gripper_flip_untried,
                thompson_gripper_flip_until_worse,
                thompson_gripper_flip_last,
                noise_last_only,
            },
        }
    }

    /// The bounds of this configuration.
    pub fn bounds(&self) -> Bounds {
        Bounds {
            context_low: self.context_low.clone(),
            context_high: self.context_high.clone(),
            waypoint_low: self.waypoint_low.clone(),
            waypoint_high: self.waypoint_high.clone(),
        }
    }

    /// The settings of this configuration: `episodes_per_waypoint` as one count per
    /// waypoint, `lr` the float32 rate the ensemble uses.
    pub fn settings(&self) -> Settings {
        Settings {
            num_waypoints: self.num_waypoints,
            episodes_per_waypoint: Episodes::PerWaypoint(self.episodes_per_waypoint.clone()),
            random_episodes: self.random_episodes,
            thompson_episodes: self.thompson_episodes,
            noise_episodes: self.noise_episodes,
            n_members: self.ensemble.n_members,
            hidden: self.ensemble.hidden.clone(),
            lr: f64::from(self.ensemble.lr),
            batch_size: self.ensemble.batch_size,
            prior_scale: f64::from(self.ensemble.prior_scale),
            train_steps: self.train_steps,
            min_samples: self.min_samples,
            n_starts: self.n_starts,
            random_starts: self.random_starts,
            start_sigma: self.start_sigma,
            max_iter: self.maximize.max_iter,
            ftol: self.maximize.ftol,
            noise_prob: self.noise_prob,
            noise_sigma: self.noise_sigma,
            gripper_index: self.gripper_index,
            gripper_flip_prob: self.gripper_flip_prob,
            reset_prob: self.reset_prob,
            reset_until: self.reset_until,
            return_scale: self.return_scale,
            normalize_returns: self.normalize_returns,
            joint_plan: self.plan.joint_plan,
            execute_tail: self.plan.execute_tail,
            carry_tail_episodes: self.plan.carry_tail_episodes,
            learn_on_prefix: self.plan.learn_on_prefix,
            whole_return_after: self.plan.whole_return_after,
            carried_skips_random: self.plan.carried_skips_random,
            whole_return_weight: self.plan.whole_return_weight,
            gripper_flip_starts: self.plan.gripper_flip_starts,
            thompson_gripper_flip_prob: self.plan.thompson_gripper_flip_prob,
            thompson_gripper_flip_myopic: self.plan.thompson_gripper_flip_myopic,
            thompson_gripper_sides: self.plan.thompson_gripper_sides,
            thompson_gripper_flip_untried: self.plan.thompson_gripper_flip_untried,
            thompson_gripper_flip_until_worse: self.plan.thompson_gripper_flip_until_worse,
            thompson_gripper_flip_last: self.plan.thompson_gripper_flip_last,
            noise_last_only: self.plan.noise_last_only,
            seed: self.seed,
        }
    }

    pub fn context_dim(&self) -> usize {
        self.context_low.len()
    }

    pub fn waypoint_dim(&self) -> usize {
        self.waypoint_low.len()
    }

    /// Input features of waypoint `j`'s reward models: the context and waypoints `0..=j`.
    pub fn input_dim(&self, j: usize) -> usize {
        self.context_dim() + (j + 1) * self.waypoint_dim()
    }

    /// Bytes the learner needs at most, by estimate (once every waypoint has its ensemble
    /// and a full dataset): every ensemble ([`limits::ensemble_bytes`], which counts the
    /// copy and the workspace of a training round), every dataset
    /// (`episodes_per_waypoint` rows of inputs and a target, f32), and the maximiser's
    /// starts and L-BFGS history over the longest trajectory (f64). Call after the size
    /// limits are checked (it saturates rather than overflows regardless).
    pub fn memory_estimate(&self) -> u64 {
        let e = &self.ensemble;
        let mut total: u64 = 0;
        for j in 0..self.num_waypoints {
            let dim = self.input_dim(j);
            let rows = self.episodes_per_waypoint.get(j).copied().unwrap_or(0) as u64;
            total = total
                .saturating_add(ensemble_bytes(e.n_members, dim, &e.hidden, e.batch_size))
                .saturating_add(rows.saturating_mul(dim as u64 + 1).saturating_mul(4));
        }
        let starts = (self.n_starts + self.random_starts + 2) as u64;
        let traj = (self.num_waypoints * self.waypoint_dim()) as u64;
        let per_start = traj.saturating_mul(2 * self.maximize.memory as u64 + 8);
        total.saturating_add(starts.saturating_mul(per_start).saturating_mul(8))
    }

    /// The engine's size limits ([`crate::limits`]) on this configuration: each size at
    /// most its ceiling, then the memory estimate within [`limits::MAX_MEMORY_BYTES`].
    fn validate_limits(&self) -> Result<()> {
        at_most(
            "context_low",
            self.context_low.len(),
            limits::MAX_CONTEXT_DIM,
        )?;
        at_most(
            "context_high",
            self.context_high.len(),
            limits::MAX_CONTEXT_DIM,
        )?;
        at_most(
            "waypoint_low",
            self.waypoint_low.len(),
            limits::MAX_WAYPOINT_DIM,
        )?;
        at_most(
            "waypoint_high",
            self.waypoint_high.len(),
            limits::MAX_WAYPOINT_DIM,
        )?;
        at_most("num_waypoints", self.num_waypoints, limits::MAX_WAYPOINTS)?;
        at_most(
            "episodes_per_waypoint",
            self.episodes_per_waypoint.len(),
            limits::MAX_WAYPOINTS,
        )?;
        if let Some(&n) = self
            .episodes_per_waypoint
            .iter()
            .find(|&&n| n > limits::MAX_EPISODES)
        {
            at_most("episodes_per_waypoint", n, limits::MAX_EPISODES)?;
        }
        at_most("train_steps", self.train_steps, limits::MAX_TRAIN_STEPS)?;
        at_most("n_starts", self.n_starts, limits::MAX_STARTS)?;
        at_most("random_starts", self.random_starts, limits::MAX_STARTS)?;
        self.ensemble.validate()?;
        self.maximize.validate()
    }

    /// The limits on what the sizes imply together (after [`Self::validate_limits`] and
    /// the ranges): the largest reward model (the last waypoint's, over the whole
    /// trajectory), and the memory estimate.
    fn validate_memory(&self) -> Result<()> {
        self.ensemble
            .validate_for(self.input_dim(self.num_waypoints - 1))?;
        check_memory("settings", self.memory_estimate())
    }

    /// Checks every setting, naming the one at fault: first the engine's size limits
    /// ([`crate::limits`]), then each setting's own range.
    pub fn validate(&self) -> Result<()> {
        self.validate_limits()?;
        if self.context_low.len() != self.context_high.len() {
            return Err(invalid(
                "context_high",
                format!(
                    "expected as many entries as context_low ({}), got {}",
                    self.context_low.len(),
                    self.context_high.len()
                ),
            ));
        }
        check_finite("context_low", &self.context_low)?;
        check_finite("context_high", &self.context_high)?;
        if let Some(i) =
            (0..self.context_dim()).find(|&i| self.context_low[i] > self.context_high[i])
        {
            return Err(invalid(
                "context_high",
                format!(
                    "expected context_low <= context_high, got {} > {} at index {i}",
                    self.context_low[i], self.context_high[i]
                ),
            ));
        }
        if self.waypoint_low.is_empty() {
            return Err(invalid(
                "waypoint_low",
                "expected at least one waypoint coordinate",
            ));
        }
        if self.waypoint_low.len() != self.waypoint_high.len() {
            return Err(invalid(
                "waypoint_high",
                format!(
                    "expected as many entries as waypoint_low ({}), got {}",
                    self.waypoint_low.len(),
                    self.waypoint_high.len()
                ),
            ));
        }
        check_finite("waypoint_low", &self.waypoint_low)?;
        check_finite("waypoint_high", &self.waypoint_high)?;
        if let Some(i) =
            (0..self.waypoint_dim()).find(|&i| self.waypoint_low[i] >= self.waypoint_high[i])
        {
            return Err(invalid(
                "waypoint_high",
                format!(
                    "expected waypoint_low < waypoint_high, got {} >= {} at index {i}",
                    self.waypoint_low[i], self.waypoint_high[i]
                ),
            ));
        }
        if self.num_waypoints == 0 {
            return Err(invalid("num_waypoints", "expected at least 1 waypoint"));
        }
        if self.episodes_per_waypoint.len() != self.num_waypoints {
            return Err(invalid(
                "episodes_per_waypoint",
                format!(
                    "expected one count per waypoint ({}), got {}",
                    self.num_waypoints,
                    self.episodes_per_waypoint.len()
                ),
            ));
        }
        if self.episodes_per_waypoint.contains(&0) {
            return Err(invalid("episodes_per_waypoint", "expected positive counts"));
        }
        if !(self.random_episodes <= self.thompson_episodes
            && self.thompson_episodes <= self.noise_episodes)
        {
            return Err(invalid(
                "thompson_episodes",
                format!(
                    "expected random_episodes <= thompson_episodes <= noise_episodes, got {} / {} / {}",
                    self.random_episodes, self.thompson_episodes, self.noise_episodes
                ),
            ));
        }
        self.ensemble.validate()?;
        self.maximize.validate()?;
        if self.n_starts == 0 {
            return Err(invalid("n_starts", "expected at least 1 start"));
        }
        let prob = |name: &str, p: f64| -> Result<()> {
            if (0.0..=1.0).contains(&p) {
                Ok(())
            } else {
                Err(invalid(
                    name,
                    format!("expected a probability in [0, 1], got {p}"),
                ))
            }
        };
        prob("noise_prob", self.noise_prob)?;
        prob("gripper_flip_prob", self.gripper_flip_prob)?;
        prob("reset_prob", self.reset_prob)?;
        prob(
            "thompson_gripper_flip_prob",
            self.plan.thompson_gripper_flip_prob,
        )?;
        let f = self.plan.whole_return_after;
        if !(0.0..=1.0).contains(&f) {
            return Err(invalid(
                "whole_return_after",
                format!("expected a fraction of the waypoint's episodes in [0, 1], got {f}"),
            ));
        }
        let w = self.plan.whole_return_weight;
        if !(0.0..=1.0).contains(&w) {
            return Err(invalid(
                "whole_return_weight",
                format!("expected a weight in [0, 1], got {w}"),
            ));
        }
        for (name, v) in [
            ("start_sigma", self.start_sigma),
            ("noise_sigma", self.noise_sigma),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(name, format!("expected a finite σ >= 0, got {v}")));
            }
        }
        if let Some(g) = self.gripper_index {
            if g >= self.waypoint_dim() {
                return Err(invalid(
                    "gripper_index",
                    format!(
                        "expected an index below the waypoint size {}, got {g}",
                        self.waypoint_dim()
                    ),
                ));
            }
        }
        if !(self.return_scale.is_finite() && self.return_scale > 0.0) {
            return Err(invalid(
                "return_scale",
                format!(
                    "expected a positive finite scale, got {}",
                    self.return_scale
                ),
            ));
        }
        self.validate_memory()
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::config;
    use super::super::SequentialBandit;
    use super::*;

    #[test]
    fn bad_settings_name_the_setting() {
        let name = |c: BanditConfig| SequentialBandit::new(c).unwrap_err().to_string();
        let base = config(2, 3, 2, vec![10, 10], 0);
        let mut c = base.clone();
        c.waypoint_high[1] = -2.0;
        assert!(name(c).starts_with("waypoint_high:"));
        let mut c = base.clone();
        c.episodes_per_waypoint = vec![10];
        assert!(name(c).starts_with("episodes_per_waypoint:"));
        let mut c = base.clone();
        c.noise_prob = 1.5;
        assert!(name(c).starts_with("noise_prob:"));
        for f in [-0.1, 1.5, f64::NAN] {
            let mut c = base.clone();
            c.plan.whole_return_after = f;
            assert!(name(c).starts_with("whole_return_after: expected a fraction"));
        }
        for w in [-0.1, 1.5, f64::NAN, f64::INFINITY] {
            let mut c = base.clone();
            c.plan.whole_return_weight = w;
            assert!(name(c).starts_with("whole_return_weight: expected a weight in [0, 1]"));
        }
        let mut c = base.clone();
        c.gripper_index = Some(3);
        assert!(name(c).starts_with("gripper_index:"));
        let mut c = base.clone();
        c.context_low[0] = f64::NAN;
        assert!(name(c).starts_with("context_low:"));
    }

    fn bounds(ctx: usize, wp: usize) -> Bounds {
        Bounds {
            context_low: vec![-1.0; ctx],
            context_high: vec![1.0; ctx],
            waypoint_low: vec![-1.0; wp],
            waypoint_high: vec![1.0; wp],
        }
    }

    #[test]
    fn defaults_are_the_components_defaults() {
        assert_eq!(Settings::default().lr, 1e-3);
        // The paper's reward models are the component's defaults; the default method adds
        // priors to them.
        let paper = BanditConfig::from_settings(
            bounds(1, 2),
            Settings {
                num_waypoints: 3,
                ..Settings::paper()
            },
        );
        assert_eq!(paper.ensemble, EnsembleConfig::default());
        assert_eq!(Settings::for_method("paper").unwrap(), Settings::paper());
        assert!(Settings::for_method("papr").is_err());
        let c = BanditConfig::new(vec![0.0], vec![1.0], vec![-1.0; 2], vec![1.0; 2], 3);
        assert_eq!(
            c.ensemble,
            EnsembleConfig {
                prior_scale: 3.0,
                ..EnsembleConfig::default()
            }
        );
        assert_eq!(c.maximize, MaximizeConfig::default());
        assert_eq!(c.episodes_per_waypoint, vec![200; 3]);
        let s = c.settings();
        assert_eq!(
            s,
            Settings {
                num_waypoints: 3,
                episodes_per_waypoint: Episodes::PerWaypoint(vec![200; 3]),
                lr: f64::from(1e-3f32),
                ..Settings::default()
            }
        );
        c.validate().unwrap();
    }

    #[test]
    fn settings_survive_a_round_trip_through_the_configuration() {
        let s = Settings {
            num_waypoints: 3,
            episodes_per_waypoint: Episodes::PerWaypoint(vec![5, 6, 7]),
            random_episodes: 1,
            thompson_episodes: 2,
            noise_episodes: 3,
            n_members: 4,
            hidden: vec![5],
            lr: 0.25,
            batch_size: 6,
            prior_scale: 1.5,
            train_steps: 7,
            min_samples: 8,
            n_starts: 9,
            random_starts: 10,
            start_sigma: 0.5,
            max_iter: 11,
            ftol: 0.125,
            noise_prob: 0.75,
            noise_sigma: 1.5,
            gripper_index: Some(1),
            gripper_flip_prob: 0.0625,
            reset_prob: 0.375,
            reset_until: 12,
            return_scale: 2.5,
            normalize_returns: false,
            joint_plan: true,
            execute_tail: true,
            carry_tail_episodes: true,
            learn_on_prefix: true,
            whole_return_after: 0.25,
            carried_skips_random: true,
            whole_return_weight: 0.375,
            gripper_flip_starts: true,
            thompson_gripper_flip_prob: 0.125,
            thompson_gripper_flip_myopic: true,
            thompson_gripper_sides: true,
            thompson_gripper_flip_untried: true,
            thompson_gripper_flip_until_worse: true,
            thompson_gripper_flip_last: true,
            noise_last_only: true,
            seed: 13,
        };
        let c = BanditConfig::from_settings(bounds(1, 2), s.clone());
        assert_eq!(c.settings(), s);
        assert_eq!(c.context_low, vec![-1.0]);
        assert_eq!(c.waypoint_high, vec![1.0; 2]);
        // One count for every waypoint becomes one per waypoint.
        let each = Settings {
            episodes_per_waypoint: Episodes::Each(4),
            ..s
        };
        let c = BanditConfig::from_settings(bounds(1, 2), each);
        assert_eq!(c.episodes_per_waypoint, vec![4; 3]);
        assert_eq!(
            c.settings().episodes_per_waypoint,
            Episodes::PerWaypoint(vec![4; 3])
        );
    }

    /// `PlanConfigPrefix` reads the fields in `PlanConfig`'s declaration order (the byte
    /// format's): each setting changed alone comes back as itself from all the fields, and
    /// from the first `n` fields every setting after the `n`-th reads as the default's.
    #[test]
    fn plan_config_prefixes_read_fields_in_declaration_order() {
        type Set = fn(&mut PlanConfig);
        const FIELDS: usize = 15;
        let changes: [Set; FIELDS] = [
            |p| p.joint_plan = true,
            |p| p.execute_tail = true,
            |p| p.carry_tail_episodes = true,
            |p| p.learn_on_prefix = true,
            |p| p.whole_return_after = 0.25,
            |p| p.carried_skips_random = true,
            |p| p.whole_return_weight = 0.5,
            |p| p.gripper_flip_starts = true,
            |p| p.thompson_gripper_flip_prob = 0.75,
            |p| p.thompson_gripper_flip_myopic = true,
            |p| p.thompson_gripper_sides = true,
            |p| p.thompson_gripper_flip_untried = true,
            |p| p.thompson_gripper_flip_until_worse = true,
            |p| p.thompson_gripper_flip_last = true,
            |p| p.noise_last_only = true,
        ];
        let all = |p: &PlanConfig| {
            let bytes = bincode::serialize(p).unwrap();
            bincode::deserialize::<PlanConfigPrefix<FIELDS>>(&bytes)
                .unwrap()
                .0
        };
        let mut every = PlanConfig::default();
        for (i, change) in changes.iter().enumerate() {
            let mut one = PlanConfig::default();
            change(&mut one);
            assert_ne!(one, PlanConfig::default(), "change {i}");
            assert_eq!(all(&one), one, "field {i} alone");
            change(&mut every);
        }
        assert_eq!(all(&every), every);
        // The first three fields, then whatever follows (the rest of a stored learner).
        let bytes = bincode::serialize(&every).unwrap();
        let three: PlanConfigPrefix<3> = bincode::deserialize(&bytes).unwrap();
        let mut expected = PlanConfig::default();
        for change in &changes[..3] {
            change(&mut expected);
        }
        assert_eq!(three.0, expected);
        // More fields than a PlanConfig has, or fewer bytes than the fields: an error.
        assert!(bincode::deserialize::<PlanConfigPrefix<{ FIELDS + 1 }>>(
            &[bytes.clone(), vec![0; 64]].concat()
        )
        .is_err());
        assert!(
            bincode::deserialize::<PlanConfigPrefix<FIELDS>>(&bytes[..bytes.len() - 1]).is_err()
        );
    }
}
