//! The sequential bandit: Algorithm 1 ("Learning Waypoints via Posterior Sampling") of
//! S. A. Mehta, S. Habibian and D. P. Losey, "Waypoint-Based Reinforcement Learning for
//! Robot Manipulation Tasks", 2024 ("the paper"), one waypoint at a time; `docs/method.md`
//! restates it.
//!
//! ```text
//!  1  for i in 1..=T:                                  # waypoint i is the MAB B_i
//!  2      initialise N reward models θ_{i,1..N}, dataset D_i ← {}
//!  3      for each interaction of B_i:
//!  4          measure the start state s⁰ (the context)
//!  5          ξ ← {}
//!  6          for each frozen ensemble j < i:          # earlier waypoints, re-solved for s⁰
//!  7              s_R^j ← argmax_s mean_n R_θ{j,n}(s⁰, (ξ, s));  ξ ← (ξ, s_R^j)
//!  8          sample n ~ uniform(1, N)                 # Thompson sampling
//!  9          s_R^i ← argmax_s R_θ{i,n}(s⁰, (ξ, s));   ξ ← (ξ, s_R^i)
//! 10          roll out ξ, measure the return R
//! 11          D_i ← D_i ∪ {(s⁰, ξ, R)}
//! 12          train every θ_{i,n} on D_i (MSE)
//! 13      freeze θ_{i,1..N}
//! ```
//!
//! [`SequentialBandit::new`] is lines 1–2 for the first waypoint; [`SequentialBandit::plan`]
//! is lines 5–9 for the context the caller measured (line 4), and returns ξ for the caller to
//! roll out (line 10); [`SequentialBandit::observe`] is lines 11–12, then — once the
//! waypoint's interactions are used up — line 13 and line 2 of the next waypoint. As the
//! authors ran it, each waypoint's interactions follow a schedule: uniform random waypoints
//! first, then Thompson sampling, then the ensemble mean (optionally with exploration
//! noise, kept inside the box); early on a random member is re-initialised now and then to
//! keep the ensemble diverse. Every phase is configurable (see [`Settings`]).
//!
//! All model inputs are normalised to [-1, 1] by their known bounds (the context box and
//! the waypoint box); the maximiser works in those normalised coordinates.
//!
//! The settings live in [`config`], the saved byte format in [`state`].

pub mod config;
#[cfg(test)]
mod fuzz;
pub mod state;

use std::borrow::Cow;

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::ensemble::{Ensemble, Head, Scratch};
use crate::error::{check_finite, check_vector, invalid, Result};
use crate::interrupt::Interrupt;
use crate::limits;
use crate::maximize::{maximize_interruptible, Maximum};

pub use config::{BanditConfig, Bounds, Episodes, PlanConfig, Settings, METHODS};
pub use state::STATE_FORMAT_VERSION;

/// How a waypoint of a plan was chosen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    /// Uniformly at random in the box.
    #[default]
    Random,
    /// Maximising one sampled member (Thompson sampling).
    Thompson(usize),
    /// Maximising the ensemble mean, then adding exploration noise.
    MeanNoise,
    /// Maximising the ensemble mean.
    Mean,
    /// The learner has learned every waypoint: all of them from their ensemble means.
    Done,
}

impl Phase {
    pub fn name(&self) -> &'static str {
        match self {
            Phase::Random => "random",
            Phase::Thompson(_) => "thompson",
            Phase::MeanNoise => "mean+noise",
            Phase::Mean => "mean",
            Phase::Done => "done",
        }
    }
}

/// The interactions of one waypoint: normalised model inputs and scaled returns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Dataset {
    input_dim: usize,
    x: Vec<f32>,
    y: Vec<f32>,
    /// Row of the highest return so far: its last waypoint is "the best seen so far".
    best: Option<usize>,
    /// Mean and standard deviation the ensemble's targets were last standardised with.
    norm: (f32, f32),
    /// Scaled returns each row earned up to each later waypoint, `later_dim` per row
    /// (`learn_on_prefix` with `carry_tail_episodes`: what the rows' targets become once
    /// they are carried to those waypoints; added in state format 5).
    later_dim: usize,
    later: Vec<f32>,
}

impl Dataset {
    fn with_later(input_dim: usize, later_dim: usize) -> Self {
        Self {
            input_dim,
            x: Vec::new(),
            y: Vec::new(),
            best: None,
            norm: (0.0, 1.0),
            later_dim,
            later: Vec::new(),
        }
    }

    /// The values the models learn, one per row: its target, or with a weight `w` of the
    /// whole return above 0 (and later returns kept) `(1 - w) · target + w · whole`, the
    /// whole return being the last of its later returns (at `w` 1 exactly that return).
    fn learned(&self, w: f32) -> Cow<'_, [f32]> {
        let ld = self.later_dim;
        if w <= 0.0 || ld == 0 {
            Cow::Borrowed(&self.y)
        } else if w >= 1.0 {
            Cow::Owned(self.later.chunks_exact(ld).map(|l| l[ld - 1]).collect())
        } else {
            Cow::Owned(
                self.later
                    .chunks_exact(ld)
                    .zip(&self.y)
                    .map(|(l, &y)| y + w * (l[ld - 1] - y))
                    .collect(),
            )
        }
    }

    fn len(&self) -> usize {
        self.y.len()
    }

    /// Appends a row: its input, its target and its `later_dim` later returns.
    fn push(&mut self, input: &[f32], target: f32, later: &[f32]) {
        debug_assert_eq!(later.len(), self.later_dim);
        self.x.extend_from_slice(input);
        self.y.push(target);
        self.later.extend_from_slice(later);
        let row = self.y.len() - 1;
        match self.best {
            Some(b) if self.y[b] >= target => {}
            _ => self.best = Some(row),
        }
    }

    /// What [`Dataset::rewind`] needs to undo pushes and a standardisation: the row count,
    /// the best row and the targets' mean and standard deviation (no copy of the rows).
    fn mark(&self) -> (usize, Option<usize>, (f32, f32)) {
        (self.len(), self.best, self.norm)
    }

    /// The dataset as it was at `mark`: the rows pushed since dropped, its best row and
    /// standardisation restored (a failed observation leaves the dataset as it was).
    fn rewind(&mut self, (len, best, norm): (usize, Option<usize>, (f32, f32))) {
        self.x.truncate(len * self.input_dim);
        self.y.truncate(len);
        self.later.truncate(len * self.later_dim);
        self.best = best;
        self.norm = norm;
    }

    /// The row of the highest target: the one kept as rows are pushed, or with a weight
    /// `w` of the whole return above 0 (and later returns kept) the row of the highest
    /// value learned ([`Dataset::learned`]; the first of equals, as `push` keeps it).
    fn best_row(&self, w: f32) -> Option<usize> {
        if w <= 0.0 || self.later_dim == 0 {
            return self.best;
        }
        let mut best: Option<(usize, f32)> = None;
        for (r, &v) in self.learned(w).iter().enumerate() {
            if best.is_none_or(|(_, b)| v > b) {
                best = Some((r, v));
            }
        }
        best.map(|(r, _)| r)
    }

    /// The rows whose last waypoint (normalised) lies within [`TRIED_RADIUS`] of `w` in
    /// every coordinate but `g` (the gripper, with the normalised value of workspace 0 as
    /// `g`'s second element), each with whether it commands the gripper on the same side
    /// of 0 as `w`.
    fn rows_near<'a>(
        &'a self,
        w: &'a [f64],
        (g, zero): (usize, f64),
    ) -> impl Iterator<Item = (usize, bool)> + 'a {
        let d = w.len();
        (0..self.len()).filter_map(move |r| {
            let row = &self.x[(r + 1) * self.input_dim - d..(r + 1) * self.input_dim];
            row.iter()
                .zip(w)
                .enumerate()
                .all(|(m, (&v, &u))| m == g || (f64::from(v) - u).abs() <= TRIED_RADIUS)
                .then(|| (r, (f64::from(row[g]) > zero) == (w[g] > zero)))
        })
    }

    /// Whether some row near `w` ([`Dataset::rows_near`]) commands the gripper on `w`'s side.
    fn tried_near(&self, w: &[f64], split: (usize, f64)) -> bool {
        self.rows_near(w, split).any(|(_, same)| same)
    }

    /// Whether the rows near `w` ([`Dataset::rows_near`]) have shown `w`'s gripper side no
    /// better than the other there: at least [`FLIP_EVIDENCE`] of them on `w`'s side, and
    /// their mean whole return (the last later return; the target without later returns)
    /// no higher than that of the rows on the other side, or no row on the other side.
    fn side_shown_worse(&self, w: &[f64], split: (usize, f64)) -> bool {
        let whole = self.learned(1.0);
        let (mut n, mut sum) = ([0usize; 2], [0.0f64; 2]);
        for (r, same) in self.rows_near(w, split) {
            n[usize::from(same)] += 1;
            sum[usize::from(same)] += f64::from(whole[r]);
        }
        n[1] >= FLIP_EVIDENCE && (n[0] == 0 || sum[1] / n[1] as f64 <= sum[0] / n[0] as f64)
    }

    /// The last `n` inputs of the best row ([`Dataset::best_row`]): its last waypoint (`n`
    /// = the waypoint's dimension: "the best waypoint seen so far") or its whole trajectory.
    fn best_tail(&self, n: usize, w: f32) -> Option<Vec<f64>> {
        self.best_row(w).map(|b| {
            let row = &self.x[b * self.input_dim..(b + 1) * self.input_dim];
            row[self.input_dim - n..]
                .iter()
                .map(|&v| v as f64)
                .collect()
        })
    }
}

/// How near (normalised units, in each coordinate: a twentieth of the box's width) a row's
/// waypoint counts as the same place for `thompson_gripper_flip_untried` and
/// `thompson_gripper_flip_until_worse`.
const TRIED_RADIUS: f64 = 0.1;

/// How many episodes of a gripper sign near a place `thompson_gripper_flip_until_worse`
/// asks for before it judges the sign there by their returns.
const FLIP_EVIDENCE: usize = 3;

/// The return of an observed episode: its total, or the return of each executed segment
/// (waypoint by waypoint, in order: their sum is the total). A waypoint learned on its
/// own prefix while the whole trajectory runs (`learn_on_prefix`) needs the segments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Returns<'a> {
    Total(f64),
    Segments(&'a [f64]),
}

impl<'a> Returns<'a> {
    /// One episode's row of a batch of returns: its segments when the batch carries a
    /// segment count, else its total (the row's one value).
    fn of_row(row: &'a [f64], segments: Option<usize>) -> Self {
        match segments {
            Some(_) => Returns::Segments(row),
            None => Returns::Total(row[0]),
        }
    }
}

/// `y` standardised by its mean and standard deviation, with that (mean, std): the
/// dataset records it to map predictions back. A constant `y` keeps std 1.
fn standardize(y: &[f32]) -> ((f32, f32), Vec<f32>) {
    let n = y.len().max(1) as f64;
    let mean = y.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = y.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
    let std = var.sqrt();
    let std = if std > 1e-12 * mean.abs().max(1.0) {
        std
    } else {
        1.0
    };
    let out = y
        .iter()
        .map(|&v| ((v as f64 - mean) / std) as f32)
        .collect();
    ((mean as f32, std as f32), out)
}

/// Later returns a row of waypoint `j`'s dataset keeps: the waypoints after `j`, when
/// episodes are carried with their return up to each waypoint (`learn_on_prefix` with
/// `execute_tail` and `carry_tail_episodes`); none otherwise.
fn later_dim(config: &BanditConfig, j: usize) -> usize {
    let p = config.plan;
    if p.execute_tail && p.carry_tail_episodes && p.learn_on_prefix {
        config.num_waypoints.saturating_sub(j + 1)
    } else {
        0
    }
}

/// A checked sample of the current waypoint: its model input, its scaled target and the
/// later returns its dataset keeps.
type SampleRow = (Vec<f32>, f32, Vec<f32>);

/// `e` with ` (at index r)` after its message (a batch's argument error, located).
fn at_index(e: crate::error::Error, r: usize) -> crate::error::Error {
    match e {
        crate::error::Error::InvalidArgument { name, msg } => {
            invalid(name, format!("{msg} (at index {r})"))
        }
        other => other,
    }
}

/// A plan: the trajectory of waypoints to roll out, and how its last waypoint was chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// `num_waypoints × waypoint_dim`, row-major, in workspace coordinates.
    pub trajectory: Vec<f64>,
    pub num_waypoints: usize,
    pub phase: Phase,
}

/// The learner of Algorithm 1.
///
/// Two learners are equal when their saved states are: `last_phase`, a report on the last
/// plan that is neither saved nor compared, is left out.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SequentialBandit {
    config: BanditConfig,
    /// One ensemble per waypoint started so far: frozen ones, then the current one.
    ensembles: Vec<Ensemble>,
    datasets: Vec<Dataset>,
    /// 0-based index of the waypoint being learned; `num_waypoints` once all are learned.
    waypoint: usize,
    /// Interactions observed for the current waypoint.
    episode: usize,
    /// Interactions observed in all.
    total_episodes: u64,
    rng: Pcg64,
    /// How the last plan chose its last waypoint ([`Phase::Random`] before any plan, and
    /// after loading: it is not part of the saved state).
    #[serde(skip)]
    last_phase: Phase,
}

impl PartialEq for SequentialBandit {
    fn eq(&self, other: &Self) -> bool {
        // Taken apart so that a new field has to be placed on one side or the other.
        let Self {
            config,
            ensembles,
            datasets,
            waypoint,
            episode,
            total_episodes,
            rng,
            last_phase: _,
        } = self;
        *config == other.config
            && *ensembles == other.ensembles
            && *datasets == other.datasets
            && *waypoint == other.waypoint
            && *episode == other.episode
            && *total_episodes == other.total_episodes
            && *rng == other.rng
    }
}

/// Salt of the seed of greedy plans' start perturbations (see [`SequentialBandit::plan`]).
const GREEDY_SALT: u64 = 0x9E37_79B9_7F4A_7C15;

/// A start `sigma`-Gaussian-perturbed around `center`, kept in the normalised box.
fn perturbed(center: &[f64], sigma: f64, rng: &mut Pcg64) -> Vec<f64> {
    center
        .iter()
        .map(|&b| {
            let z: f64 = StandardNormal.sample(rng);
            (b + sigma * z).clamp(-1.0, 1.0)
        })
        .collect()
}

/// A uniformly random point of the normalised box `[-1, 1]^n`.
fn uniform(n: usize, rng: &mut Pcg64) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-1.0..=1.0)).collect()
}

fn normalize(v: f64, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        2.0 * (v - lo) / (hi - lo) - 1.0
    } else {
        0.0
    }
}

fn denormalize(u: f64, lo: f64, hi: f64) -> f64 {
    lo + (u + 1.0) * 0.5 * (hi - lo)
}

impl SequentialBandit {
    /// Lines 1–2 of Algorithm 1 for the first waypoint: a fresh learner at waypoint 0.
    pub fn new(config: BanditConfig) -> Result<Self> {
        config.validate()?;
        let mut rng = Pcg64::seed_from_u64(config.seed);
        let dim = config.context_dim() + config.waypoint_dim();
        let ensemble = Ensemble::new(config.ensemble.clone(), dim, &mut rng)?;
        Ok(Self {
            ensembles: vec![ensemble],
            datasets: vec![Dataset::with_later(dim, later_dim(&config, 0))],
            config,
            waypoint: 0,
            episode: 0,
            total_episodes: 0,
            rng,
            last_phase: Phase::Random,
        })
    }

    pub fn config(&self) -> &BanditConfig {
        &self.config
    }

    /// 0-based index of the waypoint being learned (`num_waypoints` when done).
    pub fn current_waypoint(&self) -> usize {
        self.waypoint
    }

    /// Interactions observed for the current waypoint.
    pub fn episode_in_waypoint(&self) -> usize {
        self.episode
    }

    pub fn total_episodes(&self) -> u64 {
        self.total_episodes
    }

    /// Whether every waypoint has been learned and frozen.
    pub fn done(&self) -> bool {
        self.waypoint >= self.config.num_waypoints
    }

    /// Samples in waypoint `i`'s dataset.
    pub fn dataset_len(&self, i: usize) -> Result<usize> {
        self.datasets.get(i).map(Dataset::len).ok_or_else(|| {
            invalid(
                "waypoint",
                format!(
                    "expected a started waypoint below {}, got {i}",
                    self.datasets.len()
                ),
            )
        })
    }

    /// The phase the next exploring plan of the current waypoint will use (before any
    /// member is sampled).
    pub fn next_phase(&self) -> Phase {
        self.phase_after(0)
    }

    /// The phase of the exploring plan `ahead` episodes after the next one, the models as
    /// they are now (the plans of one batch: [`SequentialBandit::plan_batch`]).
    fn phase_after(&self, ahead: usize) -> Phase {
        if self.done() {
            return Phase::Done;
        }
        let e = self.episode + ahead;
        let trained = self.ensembles[self.waypoint].train_steps() > 0;
        let c = &self.config;
        // A waypoint whose dataset starts with the last one's episodes is sampled from its
        // posterior as soon as its ensemble is trained (`PlanConfig::carried_starts_trained`).
        let carried = c.plan.carried_starts_trained() && self.waypoint > 0;
        if (e < c.random_episodes && !carried) || !trained {
            Phase::Random
        } else if e < c.thompson_episodes
            || (c.plan.noise_last_only
                && self.waypoint + 1 < c.num_waypoints
                && e < c.noise_episodes)
        {
            Phase::Thompson(0)
        } else if e < c.noise_episodes {
            Phase::MeanNoise
        } else {
            Phase::Mean
        }
    }

    fn normalized_context(&self, context: &[f64]) -> Result<Vec<f32>> {
        check_vector("context", context, self.config.context_dim())?;
        let c = &self.config;
        Ok((0..context.len())
            .map(|i| normalize(context[i], c.context_low[i], c.context_high[i]) as f32)
            .collect())
    }

    fn normalized_waypoint(&self, w: &[f64]) -> Vec<f32> {
        let c = &self.config;
        (0..w.len())
            .map(|i| normalize(w[i], c.waypoint_low[i], c.waypoint_high[i]) as f32)
            .collect()
    }

    fn starts(&self, j: usize, rng: &mut Pcg64) -> Vec<Vec<f64>> {
        let c = &self.config;
        let d = c.waypoint_dim();
        let mut starts = Vec::with_capacity(c.n_starts + c.random_starts);
        match self.datasets[j].best_tail(d, self.trained_whole_weight(j)) {
            Some(best) => {
                let best: Vec<f64> = best.iter().map(|v| v.clamp(-1.0, 1.0)).collect();
                starts.push(best.clone());
                for _ in 1..c.n_starts {
                    starts.push(perturbed(&best, c.start_sigma, rng));
                }
            }
            None => {
                for _ in 0..c.n_starts {
                    starts.push(uniform(d, rng));
                }
            }
        }
        for _ in 0..c.random_starts {
            starts.push(uniform(d, rng));
        }
        if let Some(flipped) = starts.first().and_then(|s| self.gripper_flipped(s, 0)) {
            starts.push(flipped);
        }
        starts
    }

    /// `gripper_flip_starts`: the normalised waypoints `w` with the gripper command of
    /// waypoint `k` flipped (its sign in workspace units, as exploration flips it, clipped
    /// to the box); None without the setting or a gripper coordinate. No random draw, so the
    /// other starts are the ones drawn without it.
    fn gripper_flipped(&self, w: &[f64], k: usize) -> Option<Vec<f64>> {
        let c = &self.config;
        c.plan.gripper_flip_starts.then_some(())?;
        self.gripper_command_flipped(w, k)
    }

    /// The normalised waypoints `w` with the gripper command of waypoint `k` flipped
    /// ([`SequentialBandit::flip_gripper`]); None without a gripper coordinate.
    fn gripper_command_flipped(&self, w: &[f64], k: usize) -> Option<Vec<f64>> {
        let g = self.config.gripper_index?;
        let mut out = w.to_vec();
        self.flip_gripper(&mut out[k * self.config.waypoint_dim()..], g);
        Some(out)
    }

    /// Flips the sign of the gripper command `w[g]` (normalised) in workspace units,
    /// clipped to the box.
    fn flip_gripper(&self, w: &mut [f64], g: usize) {
        let (lo, hi) = (self.config.waypoint_low[g], self.config.waypoint_high[g]);
        w[g] = normalize(-denormalize(w[g], lo, hi), lo, hi).clamp(-1.0, 1.0);
    }

    /// argmax over the normalised box of `head` of ensemble `j`, given the normalised
    /// prefix `[context, waypoints 0..j]`.
    fn maximize_waypoint(
        &self,
        j: usize,
        head: Head,
        prefix: &[f32],
        rng: &mut Pcg64,
        it: Interrupt<'_>,
    ) -> Result<Vec<f64>> {
        let starts = self.starts(j, rng);
        self.maximize_tail(j, head, prefix, &starts, it)
    }

    /// argmax of `head` of ensemble `j` over the last inputs of its model (as many as a
    /// start has: one waypoint, or the whole trajectory), the first ones fixed to `fixed`
    /// (normalised), from `starts`, inside the normalised box.
    fn maximize_tail(
        &self,
        j: usize,
        head: Head,
        fixed: &[f32],
        starts: &[Vec<f64>],
        it: Interrupt<'_>,
    ) -> Result<Vec<f64>> {
        let n = starts.first().map_or(0, Vec::len);
        let (lo, hi) = (vec![-1.0; n], vec![1.0; n]);
        Ok(self
            .maximize_tail_in(j, head, fixed, starts, (&lo, &hi), it)?
            .x)
    }

    /// [`SequentialBandit::maximize_tail`] inside the normalised box `lo..hi` (within
    /// `-1..1`), with the objective's value at the maximum.
    fn maximize_tail_in(
        &self,
        j: usize,
        head: Head,
        fixed: &[f32],
        starts: &[Vec<f64>],
        (lo, hi): (&[f64], &[f64]),
        it: Interrupt<'_>,
    ) -> Result<Maximum> {
        let ens = &self.ensembles[j];
        let p = fixed.len();
        let objective = |w: &[f64], g: &mut [f64]| -> f64 {
            thread_local! {
                static BUF: std::cell::RefCell<(Vec<f32>, Vec<f32>, Option<Scratch>)> =
                    const { std::cell::RefCell::new((Vec::new(), Vec::new(), None)) };
            }
            BUF.with(|b| {
                let (x, gx, sc) = &mut *b.borrow_mut();
                x.clear();
                x.extend_from_slice(fixed);
                x.extend(w.iter().map(|&v| v as f32));
                gx.resize(x.len(), 0.0);
                let sc = match sc {
                    Some(s) if s.fits(ens) => s,
                    _ => sc.insert(Scratch::new(ens)),
                };
                let v = ens.value_grad_unchecked(head, x, gx, sc);
                for (gi, &gv) in g.iter_mut().zip(&gx[p..]) {
                    *gi = gv as f64;
                }
                v as f64
            })
        };
        maximize_interruptible(&objective, starts, lo, hi, &self.config.maximize, it)
    }

    /// `thompson_gripper_sides`: [`SequentialBandit::maximize_waypoint`] once with the
    /// gripper command of the waypoint held below 0 (workspace units) and once above, from
    /// the same starts (each mirrored onto the side, as [`SequentialBandit::flip_gripper`]
    /// mirrors it), and the waypoint of the higher value; ties keep the side below. One
    /// maximisation as without it where there is no gripper coordinate or its box does
    /// not hold 0 inside.
    fn maximize_waypoint_both_sides(
        &self,
        j: usize,
        head: Head,
        prefix: &[f32],
        rng: &mut Pcg64,
        it: Interrupt<'_>,
    ) -> Result<Vec<f64>> {
        let starts = self.starts(j, rng);
        let Some((g, zero)) = self.gripper_zero() else {
            return self.maximize_tail(j, head, prefix, &starts, it);
        };
        let d = self.config.waypoint_dim();
        let on_side = |(side_lo, side_hi): (f64, f64)| -> Result<Maximum> {
            let (mut lo, mut hi) = (vec![-1.0; d], vec![1.0; d]);
            (lo[g], hi[g]) = (side_lo, side_hi);
            let starts: Vec<Vec<f64>> = starts
                .iter()
                .map(|s| {
                    let mut s = s.clone();
                    if s[g] < side_lo || s[g] > side_hi {
                        self.flip_gripper(&mut s, g);
                    }
                    s[g] = s[g].clamp(side_lo, side_hi);
                    s
                })
                .collect();
            self.maximize_tail_in(j, head, prefix, &starts, (&lo, &hi), it)
        };
        let below = on_side((-1.0, zero))?;
        let above = on_side((zero, 1.0))?;
        Ok(if above.value > below.value {
            above.x
        } else {
            below.x
        })
    }

    /// The gripper coordinate and the normalised value that splits its two signs: where 0
    /// (workspace units) lies, or the box's lower end (a flip clips onto it) where the box
    /// does not hold 0 inside; None without a gripper coordinate.
    fn gripper_sign_split(&self) -> Option<(usize, f64)> {
        let g = self.config.gripper_index?;
        Some(self.gripper_zero().unwrap_or((g, -1.0)))
    }

    /// The gripper coordinate and where 0 (workspace units) lies in its normalised range,
    /// where the box holds 0 strictly inside; None otherwise.
    fn gripper_zero(&self) -> Option<(usize, f64)> {
        let g = self.config.gripper_index?;
        let (lo, hi) = (self.config.waypoint_low[g], self.config.waypoint_high[g]);
        (lo < 0.0 && hi > 0.0).then(|| (g, normalize(0.0, lo, hi)))
    }

    /// The starts of a whole-trajectory maximisation of ensemble `j` (`joint_plan`): the
    /// sequential plan `seq`, the best trajectory of `j`'s dataset, `n_starts - 1`
    /// perturbations of `seq` and `random_starts` uniform ones (normalised units), and with
    /// `gripper_flip_starts` one copy of `seq` per waypoint with that waypoint's gripper
    /// command flipped.
    fn joint_starts(&self, j: usize, seq: &[f64], rng: &mut Pcg64) -> Vec<Vec<f64>> {
        let c = &self.config;
        let mut starts = vec![seq.to_vec()];
        let w = self.trained_whole_weight(j);
        if let Some(best) = self.datasets[j].best_tail(seq.len(), w) {
            starts.push(best.iter().map(|v| v.clamp(-1.0, 1.0)).collect());
        }
        for _ in 1..c.n_starts {
            starts.push(perturbed(seq, c.start_sigma, rng));
        }
        for _ in 0..c.random_starts {
            starts.push(uniform(seq.len(), rng));
        }
        for k in 0..seq.len() / c.waypoint_dim() {
            starts.extend(self.gripper_flipped(seq, k));
        }
        starts
    }

    /// Lines 5–9 of Algorithm 1: the trajectory to roll out from `context`.
    ///
    /// With `explore`, the current waypoint follows the schedule (random, Thompson, mean
    /// with noise, mean); without it, every waypoint comes from its ensemble mean (the
    /// greedy plan, for evaluation: a pure function of the learner and the context — its
    /// maximiser starts are drawn from a fixed seed — so it never changes what the learner
    /// does next and the same context always gets the same plan). Returns
    /// `current_waypoint + 1` waypoints while learning and all `num_waypoints` once done.
    /// Either way the plan's phase becomes [`SequentialBandit::last_phase`].
    pub fn plan(&mut self, context: &[f64], explore: bool) -> Result<Plan> {
        self.plan_interruptible(context, explore, None, Interrupt::NEVER)
    }

    /// [`SequentialBandit::plan`] (`seed` None) or [`SequentialBandit::plan_seeded`],
    /// checking `it` between maximiser iterations. A failed or interrupted plan changes
    /// nothing (its random stream is a copy, committed on success).
    pub fn plan_interruptible(
        &mut self,
        context: &[f64],
        explore: bool,
        seed: Option<u64>,
        it: Interrupt<'_>,
    ) -> Result<Plan> {
        let plan = match seed {
            Some(seed) => {
                let ctx = self.normalized_context(context)?;
                let mut rng = Pcg64::seed_from_u64(seed);
                self.plan_with(&ctx, explore, &mut rng, it)?
            }
            None if explore => {
                let ctx = self.normalized_context(context)?;
                let mut rng = self.rng.clone();
                let plan = self.plan_with(&ctx, true, &mut rng, it)?;
                self.rng = rng;
                plan
            }
            None => self.plan_greedy_interruptible(context, it)?,
        };
        self.last_phase = plan.phase;
        Ok(plan)
    }

    /// A plan like [`SequentialBandit::plan`] whose random choices (member, noise, starts)
    /// come from `seed` instead of the learner's stream: it changes nothing in the learner
    /// but [`SequentialBandit::last_phase`].
    pub fn plan_seeded(&mut self, context: &[f64], explore: bool, seed: u64) -> Result<Plan> {
        self.plan_interruptible(context, explore, Some(seed), Interrupt::NEVER)
    }

    /// Plans for `k` episodes at once, one per context (`contexts` is `k × context_dim`,
    /// row-major): the plans of a vector env's round. Exploring, plan `j` is the plan of the
    /// episode `j` after the next one, from the models as they are now: its phase is that
    /// episode's in the schedule, and in the Thompson phase each plan maximises its own
    /// sampled member (batch Thompson sampling). A batch never spans two waypoints (the
    /// next one's models do not exist yet): exploring, `k` may not exceed the episodes left
    /// of the current waypoint. `k = 1` is exactly [`SequentialBandit::plan`]. For `k > 1`
    /// the `k` plans run in parallel, each drawing from its own stream seeded from the
    /// learner's (which moves on by `k` draws), so they do not depend on the thread count.
    /// Without `explore`, each is [`SequentialBandit::plan_greedy`]'s plan. A failed or
    /// interrupted batch changes nothing; [`SequentialBandit::last_phase`] becomes the last
    /// plan's phase.
    pub fn plan_batch_interruptible(
        &mut self,
        contexts: &[f64],
        k: usize,
        explore: bool,
        it: Interrupt<'_>,
    ) -> Result<Vec<Plan>> {
        let c = self.config.context_dim();
        if k == 0 || contexts.len() != k * c {
            return Err(invalid(
                "contexts",
                format!(
                    "expected shape (k, {c}) with k >= 1, got {} values for k = {k}",
                    contexts.len()
                ),
            ));
        }
        if explore && !self.done() {
            let i = self.waypoint;
            let left = self.config.episodes_per_waypoint[i] - self.episode;
            if k > left {
                return Err(invalid(
                    "contexts",
                    format!(
                        "expected at most {left} contexts (the episodes left of waypoint {}; \
                         a batch never spans two waypoints), got {k}",
                        i + 1
                    ),
                ));
            }
        }
        if k == 1 {
            return Ok(vec![self.plan_interruptible(contexts, explore, None, it)?]);
        }
        let ctxs = contexts
            .chunks_exact(c)
            .map(|x| self.normalized_context(x))
            .collect::<Result<Vec<_>>>()?;
        let mut rng = self.rng.clone();
        let seeds: Vec<u64> = if explore {
            (0..k).map(|_| rng.random()).collect()
        } else {
            vec![self.config.seed ^ GREEDY_SALT; k]
        };
        let this = &*self;
        let plans = (0..k)
            .into_par_iter()
            .map(|j| {
                let mut r = Pcg64::seed_from_u64(seeds[j]);
                this.plan_ahead(&ctxs[j], explore, j, &mut r, it)
            })
            .collect::<Vec<Result<Plan>>>()
            .into_iter()
            .collect::<Result<Vec<Plan>>>()?;
        if explore {
            self.rng = rng;
        }
        self.last_phase = plans[k - 1].phase;
        Ok(plans)
    }

    /// How the last successful plan ([`SequentialBandit::plan`] or
    /// [`SequentialBandit::plan_seeded`]) chose its last waypoint; [`Phase::Random`] before
    /// the first one (and after loading: it is not saved).
    pub fn last_phase(&self) -> Phase {
        self.last_phase
    }

    /// Restarts the learner's random stream from `seed` (data and models are kept).
    pub fn reseed(&mut self, seed: u64) {
        self.config.seed = seed;
        self.rng = Pcg64::seed_from_u64(seed);
    }

    /// The greedy plan of [`SequentialBandit::plan`] (`explore = false`), from `&self`
    /// (it leaves [`SequentialBandit::last_phase`] alone).
    pub fn plan_greedy(&self, context: &[f64]) -> Result<Plan> {
        self.plan_greedy_interruptible(context, Interrupt::NEVER)
    }

    fn plan_greedy_interruptible(&self, context: &[f64], it: Interrupt<'_>) -> Result<Plan> {
        let ctx = self.normalized_context(context)?;
        let mut rng = Pcg64::seed_from_u64(self.config.seed ^ GREEDY_SALT);
        self.plan_with(&ctx, false, &mut rng, it)
    }

    fn plan_with(
        &self,
        ctx: &[f32],
        explore: bool,
        rng: &mut Pcg64,
        it: Interrupt<'_>,
    ) -> Result<Plan> {
        self.plan_ahead(ctx, explore, 0, rng, it)
    }

    /// [`SequentialBandit::plan_with`] for the episode `ahead` episodes after the next one
    /// (its phase in the schedule; the models as they are now).
    fn plan_ahead(
        &self,
        ctx: &[f32],
        explore: bool,
        ahead: usize,
        rng: &mut Pcg64,
        it: Interrupt<'_>,
    ) -> Result<Plan> {
        let c = &self.config;
        let d = c.waypoint_dim();
        let mut prefix = ctx.to_vec();
        let mut traj_n: Vec<f64> = Vec::new();
        // Lines 6–7: earlier waypoints, re-solved for this context on their frozen
        // ensembles' means.
        let frozen = self.waypoint.min(c.num_waypoints);
        let mut phase = match (self.done(), explore) {
            (true, _) => Phase::Done,
            (false, true) => self.phase_after(ahead),
            (false, false) => Phase::Mean,
        };
        for j in 0..frozen {
            let w = self.maximize_waypoint(j, Head::Mean, &prefix, rng, it)?;
            prefix.extend(w.iter().map(|&v| v as f32));
            traj_n.extend(w);
        }
        // `joint_plan`: the frozen waypoints, re-chosen together on the last frozen
        // ensemble's mean (the return of the longest prefix learned so far), started from
        // the chain above. The plan once every waypoint is learned is re-chosen below.
        if c.plan.joint_plan
            && !self.done()
            && frozen >= 2
            && self.ensembles[frozen - 1].train_steps() > 0
        {
            let starts = self.joint_starts(frozen - 1, &traj_n, rng);
            traj_n = self.maximize_tail(frozen - 1, Head::Mean, ctx, &starts, it)?;
            prefix.truncate(ctx.len());
            prefix.extend(traj_n.iter().map(|&v| v as f32));
        }
        if !self.done() {
            let i = self.waypoint;
            let trained = self.ensembles[i].train_steps() > 0;
            // Lines 8–9 (Thompson sampling), or the schedule's other phases.
            let w = match phase {
                Phase::Random => uniform(d, rng),
                Phase::Thompson(_) => {
                    let k = rng.random_range(0..self.ensembles[i].n_members());
                    phase = Phase::Thompson(k);
                    let w = if c.plan.thompson_gripper_sides {
                        self.maximize_waypoint_both_sides(i, Head::Member(k), &prefix, rng, it)?
                    } else {
                        self.maximize_waypoint(i, Head::Member(k), &prefix, rng, it)?
                    };
                    let mut w = if c.plan.joint_plan && i >= 1 {
                        // The sampled member chooses the whole trajectory so far: the
                        // posterior sample covers how the earlier waypoints are chosen.
                        let mut seq = traj_n.clone();
                        seq.extend(w);
                        let starts = self.joint_starts(i, &seq, rng);
                        let joint = self.maximize_tail(i, Head::Member(k), ctx, &starts, it)?;
                        traj_n.clear();
                        joint
                    } else {
                        w
                    };
                    // `thompson_gripper_flip_prob` (no draw at 0): the waypoint learned
                    // with its gripper command flipped, the last in `w`; with
                    // `thompson_gripper_flip_untried` only where that is new, with
                    // `thompson_gripper_flip_until_worse` until it has been shown worse.
                    let p = self.thompson_flip_prob(i);
                    if p > 0.0 && rng.random_bool(p) {
                        if let Some(flipped) = self.gripper_command_flipped(&w, w.len() / d - 1) {
                            let last = &flipped[flipped.len() - d..];
                            let data = &self.datasets[i];
                            let dropped = self.gripper_sign_split().is_some_and(|split| {
                                (c.plan.thompson_gripper_flip_untried
                                    && data.tried_near(last, split))
                                    || (c.plan.thompson_gripper_flip_until_worse
                                        && data.side_shown_worse(last, split))
                            });
                            if !dropped {
                                w = flipped;
                            }
                        }
                    }
                    w
                }
                Phase::MeanNoise => {
                    let mut w = self.maximize_waypoint(i, Head::Mean, &prefix, rng, it)?;
                    self.add_noise(&mut w, rng);
                    w
                }
                Phase::Mean | Phase::Done if trained => {
                    self.maximize_waypoint(i, Head::Mean, &prefix, rng, it)?
                }
                // Greedy plan before any training: the best waypoint seen so far, else the
                // centre of the box.
                _ => self.datasets[i]
                    .best_tail(d, self.trained_whole_weight(i))
                    .unwrap_or_else(|| vec![0.0; d]),
            };
            traj_n.extend(w);
        }
        let k = traj_n.len() / d;
        // `joint_plan`: a greedy plan re-chooses every waypoint on the ensemble of the last
        // one (whose targets are the return of the whole trajectory planned), started from
        // the sequential plan above.
        let last = k - 1;
        if c.plan.joint_plan
            && k >= 2
            && matches!(phase, Phase::Mean | Phase::Done)
            && self.ensembles[last].train_steps() > 0
        {
            let starts = self.joint_starts(last, &traj_n, rng);
            traj_n = self.maximize_tail(last, Head::Mean, ctx, &starts, it)?;
        }
        // `execute_tail`: the waypoints not learned yet at the centre of their box, the
        // gripper as the last planned waypoint commands it, so the episode runs to its end.
        let mut k = k;
        if c.plan.execute_tail && k < c.num_waypoints {
            let mut rest = vec![0.0; d];
            if let Some(g) = c.gripper_index {
                rest[g] = traj_n[(k - 1) * d + g];
            }
            for _ in k..c.num_waypoints {
                traj_n.extend_from_slice(&rest);
            }
            k = c.num_waypoints;
        }
        let trajectory = traj_n
            .chunks_exact(d)
            .flat_map(|w| {
                (0..d).map(move |m| {
                    denormalize(w[m].clamp(-1.0, 1.0), c.waypoint_low[m], c.waypoint_high[m])
                })
            })
            .collect();
        Ok(Plan {
            trajectory,
            num_waypoints: k,
            phase,
        })
    }

    /// The authors' exploration: with `noise_prob` add N(0, σ²) to the non-gripper
    /// coordinates, with `gripper_flip_prob` flip the gripper's sign; then clip to the box.
    fn add_noise(&self, w: &mut [f64], rng: &mut Pcg64) {
        let c = &self.config;
        if rng.random_bool(c.noise_prob) {
            for (m, v) in w.iter_mut().enumerate() {
                if Some(m) != c.gripper_index {
                    let z: f64 = StandardNormal.sample(rng);
                    *v += c.noise_sigma * z;
                }
            }
        }
        if let Some(g) = c.gripper_index {
            if rng.random_bool(c.gripper_flip_prob) {
                self.flip_gripper(w, g);
            }
        }
        for v in w.iter_mut() {
            *v = v.clamp(-1.0, 1.0);
        }
    }

    fn check_trajectory(&self, trajectory: &[f64], rows: usize) -> Result<usize> {
        let d = self.config.waypoint_dim();
        if trajectory.len() % d != 0 || trajectory.len() / d < rows {
            return Err(invalid(
                "trajectory",
                format!(
                    "expected at least {rows} waypoints of {d} values (shape (k, {d}) with k >= {rows}), got {} values",
                    trajectory.len()
                ),
            ));
        }
        check_finite("trajectory", trajectory)?;
        Ok(trajectory.len() / d)
    }

    fn model_input(&self, ctx: &[f32], trajectory: &[f64], rows: usize) -> Vec<f32> {
        let d = self.config.waypoint_dim();
        let mut x = ctx.to_vec();
        for w in trajectory.chunks_exact(d).take(rows) {
            x.extend(self.normalized_waypoint(w));
        }
        x
    }

    /// Lines 11–12 of Algorithm 1: record `(context, trajectory, return)` for the current
    /// waypoint, train its ensemble, advance the schedule, and — line 13 — freeze the
    /// ensemble when the waypoint's interactions are used up. `trajectory` holds at least
    /// `current_waypoint + 1` waypoints (`k × waypoint_dim`, row-major, as executed);
    /// later ones are ignored. Once every waypoint is learned, it only counts the episode.
    pub fn observe(&mut self, context: &[f64], trajectory: &[f64], ret: f64) -> Result<()> {
        self.observe_interruptible(context, trajectory, ret, Interrupt::NEVER)
    }

    /// [`SequentialBandit::observe`], checking `it` between Adam steps. Every argument is
    /// checked before anything changes, and a call that fails or is interrupted after that
    /// restores what it changed: a failed observation leaves the learner as it was.
    pub fn observe_interruptible(
        &mut self,
        context: &[f64],
        trajectory: &[f64],
        ret: f64,
        it: Interrupt<'_>,
    ) -> Result<()> {
        self.observe_returns(context, trajectory, Returns::Total(ret), it)
    }

    /// [`SequentialBandit::observe_interruptible`] with the episode's return as a total or
    /// as the return of each executed segment ([`Returns`]).
    pub fn observe_returns(
        &mut self,
        context: &[f64],
        trajectory: &[f64],
        ret: Returns<'_>,
        it: Interrupt<'_>,
    ) -> Result<()> {
        self.observe_one("ret", context, trajectory, ret, it)
    }

    /// [`SequentialBandit::observe_returns`], its return errors naming `name`.
    fn observe_one(
        &mut self,
        name: &str,
        context: &[f64],
        trajectory: &[f64],
        ret: Returns<'_>,
        it: Interrupt<'_>,
    ) -> Result<()> {
        let ctx = self.normalized_context(context)?;
        match ret {
            Returns::Total(r) if !r.is_finite() => {
                return Err(invalid(name, format!("expected a finite return, got {r}")));
            }
            Returns::Segments(s) => check_finite(name, s)?,
            Returns::Total(_) => {}
        }
        if self.done() {
            let rows = self.check_trajectory(trajectory, 1)?;
            self.targets(name, ret, rows)?;
            self.total_episodes += 1;
            return Ok(());
        }
        let i = self.waypoint;
        let rows = self.check_trajectory(trajectory, i + 1)?;
        let x = self.model_input(&ctx, trajectory, i + 1);
        let (target, later) = self.targets(name, ret, rows)?;
        if self.datasets[i].len() >= limits::MAX_DATASET_ROWS {
            return Err(invalid(
                "trajectory",
                format!(
                    "waypoint {i}'s dataset holds {} samples, the engine's limit",
                    limits::MAX_DATASET_ROWS
                ),
            ));
        }
        // What the rest may change, restored if it fails (it can only be interrupted); the
        // dataset only grows, so a mark rewinds it without a copy of its rows.
        let (mark, ensemble, rng) = (
            self.datasets[i].mark(),
            self.ensembles[i].clone(),
            self.rng.clone(),
        );
        let trained = self.record_and_train(i, &x, target, &later, it);
        if let Err(e) = trained {
            self.datasets[i].rewind(mark);
            (self.ensembles[i], self.rng) = (ensemble, rng);
            return Err(e);
        }
        self.episode += 1;
        self.total_episodes += 1;
        if self.episode >= self.config.episodes_per_waypoint[i] {
            self.freeze()?;
        }
        Ok(())
    }

    /// [`SequentialBandit::observe`] for `k` episodes at once (a vector env's round,
    /// planned by [`SequentialBandit::plan_batch_interruptible`]): `contexts` is
    /// `k × context_dim`, `trajectories` `k × rows × waypoint_dim` (each episode's executed
    /// waypoints, `rows >= current_waypoint + 1`), `returns` `k` values. Every sample joins
    /// the dataset (with the member resets of each interaction), then the ensemble trains
    /// once, with as many Adam steps as `k` single observations would have made
    /// (`train_steps` for each one after which the dataset holds more than `min_samples`),
    /// and the schedule moves on by `k`. `k` may not exceed the episodes left of the
    /// current waypoint. `k = 1` is exactly [`SequentialBandit::observe`]. Everything is
    /// checked before anything changes, and a failed or interrupted call restores what it
    /// changed.
    pub fn observe_batch_interruptible(
        &mut self,
        contexts: &[f64],
        trajectories: &[f64],
        returns: &[f64],
        it: Interrupt<'_>,
    ) -> Result<()> {
        self.observe_batch_returns(contexts, trajectories, returns, None, it)
    }

    /// [`SequentialBandit::observe_batch_interruptible`] with `segments = Some(s)`:
    /// `returns` holds `k × s` values, each episode's segment returns (zeros past the
    /// segments an episode executed), as [`Returns::Segments`]; `None`: `k` totals.
    pub fn observe_batch_returns(
        &mut self,
        contexts: &[f64],
        trajectories: &[f64],
        returns: &[f64],
        segments: Option<usize>,
        it: Interrupt<'_>,
    ) -> Result<()> {
        let s = segments.unwrap_or(1);
        if s == 0 || returns.len() % s != 0 {
            return Err(invalid(
                "returns",
                format!(
                    "expected shape (k, {s}) (the segment returns of each episode), got {} values",
                    returns.len()
                ),
            ));
        }
        let k = returns.len() / s;
        let c = self.config.context_dim();
        let d = self.config.waypoint_dim();
        if k == 0 || contexts.len() != k * c {
            return Err(invalid(
                "contexts",
                format!(
                    "expected shape (k, {c}) with k = len(returns) = {k} >= 1, got {} values",
                    contexts.len()
                ),
            ));
        }
        if trajectories.len() % (k * d) != 0 {
            return Err(invalid(
                "trajectories",
                format!(
                    "expected shape ({k}, rows, {d}), got {} values",
                    trajectories.len()
                ),
            ));
        }
        let per = trajectories.len() / k;
        if k == 1 {
            let ret = Returns::of_row(returns, segments);
            return self.observe_one("returns", contexts, trajectories, ret, it);
        }
        check_finite("returns", returns)?;
        if self.done() {
            for (t, r) in trajectories.chunks_exact(per).zip(returns.chunks_exact(s)) {
                let rows = self.check_trajectory(t, 1)?;
                self.targets("returns", Returns::of_row(r, segments), rows)?;
            }
            self.total_episodes += k as u64;
            return Ok(());
        }
        let i = self.waypoint;
        let left = self.config.episodes_per_waypoint[i] - self.episode;
        if k > left {
            return Err(invalid(
                "returns",
                format!(
                    "expected at most {left} episodes (those left of waypoint {}), got {k}",
                    i + 1
                ),
            ));
        }
        let rows = self.sample_rows(contexts, trajectories, per, returns, segments)?;
        let (mark, ensemble, rng) = (
            self.datasets[i].mark(),
            self.ensembles[i].clone(),
            self.rng.clone(),
        );
        let before = self.datasets[i].len();
        let mut recorded = Ok(());
        for (j, (x, target, later)) in rows.iter().enumerate() {
            recorded = self.record(i, x, (*target, later), j);
            if recorded.is_err() {
                break;
            }
        }
        // The Adam steps k single observations make: one round per sample after which the
        // dataset holds more than `min_samples`.
        let min = self.config.min_samples;
        let rounds = (before + 1..=before + k).filter(|&n| n > min).count();
        let trained = recorded.and_then(|()| {
            self.train_current_for(self.config.train_steps.saturating_mul(rounds), it)
        });
        if let Err(e) = trained {
            self.datasets[i].rewind(mark);
            (self.ensembles[i], self.rng) = (ensemble, rng);
            return Err(e);
        }
        self.episode += k;
        self.total_episodes += k as u64;
        if self.episode >= self.config.episodes_per_waypoint[i] {
            self.freeze()?;
        }
        Ok(())
    }

    /// Lines 11–12 of [`SequentialBandit::observe`] once its arguments are checked.
    fn record_and_train(
        &mut self,
        i: usize,
        x: &[f32],
        target: f32,
        later: &[f32],
        it: Interrupt<'_>,
    ) -> Result<()> {
        self.record(i, x, (target, later), 0)?;
        self.train_current(it)
    }

    /// The scaled training target of the current waypoint's model, and the later returns
    /// its dataset keeps ([`later_dim`]), from an episode's returns (`rows` waypoints
    /// executed; missing segments of an episode that ended early earned nothing). `name`
    /// is the argument an error names.
    fn targets(&self, name: &str, ret: Returns<'_>, rows: usize) -> Result<(f32, Vec<f32>)> {
        let c = &self.config;
        let t = c.num_waypoints;
        let i = self.waypoint.min(t - 1);
        // With the tail executed, the prefix return is cut out of the segments.
        let prefix = !self.done() && c.plan.execute_tail && self.learns_on_prefix(i);
        let scaled = |v: f64| -> Result<f32> {
            let y = (v * c.return_scale) as f32;
            if y.is_finite() {
                Ok(y)
            } else {
                Err(invalid(
                    name,
                    format!("return {v} × return_scale overflows float32"),
                ))
            }
        };
        match ret {
            Returns::Total(r) if prefix => Err(invalid(
                name,
                format!(
                    "expected the return of each executed waypoint's segment (1 to {rows} \
                     values, in order), got one total: with learn_on_prefix waypoint {} is \
                     learned on the return of its own prefix while the whole trajectory runs \
                     (total {r})",
                    i + 1
                ),
            )),
            Returns::Total(r) => Ok((scaled(r)?, Vec::new())),
            Returns::Segments(s) => {
                if s.is_empty() || s.len() > rows {
                    return Err(invalid(
                        name,
                        format!(
                            "expected 1 to {rows} segment returns (one per executed waypoint), \
                             got {}",
                            s.len()
                        ),
                    ));
                }
                // Summed left to right, as a caller adding the segments in order would.
                let mut cum = Vec::with_capacity(t);
                let mut acc = 0.0;
                for m in 0..t.max(s.len()) {
                    if let Some(&v) = s.get(m) {
                        acc += v;
                    }
                    cum.push(acc);
                }
                if !prefix {
                    return Ok((scaled(acc)?, Vec::new()));
                }
                let later = cum[i + 1..i + 1 + later_dim(c, i)]
                    .iter()
                    .map(|&v| scaled(v))
                    .collect::<Result<Vec<f32>>>()?;
                Ok((scaled(cum[i])?, later))
            }
        }
    }

    /// Line 11 for the episode `ahead` episodes after the next one: the sample joins the
    /// dataset and, early on, now and then one random member is re-initialised (diversity).
    fn record(
        &mut self,
        i: usize,
        x: &[f32],
        (target, later): (f32, &[f32]),
        ahead: usize,
    ) -> Result<()> {
        self.datasets[i].push(x, target, later);
        if self.episode + ahead < self.config.reset_until
            && self.config.reset_prob > 0.0
            && self.rng.random_bool(self.config.reset_prob)
        {
            let k = self.rng.random_range(0..self.ensembles[i].n_members());
            self.ensembles[i].reset_member(k, &mut self.rng)?;
        }
        Ok(())
    }

    fn train_current(&mut self, it: Interrupt<'_>) -> Result<()> {
        self.train_current_for(self.config.train_steps, it)
    }

    /// `steps` Adam steps per member on the current waypoint's dataset, once it holds more
    /// than `min_samples`.
    fn train_current_for(&mut self, steps: usize, it: Interrupt<'_>) -> Result<()> {
        let i = self.waypoint;
        if self.datasets[i].len() <= self.config.min_samples || steps == 0 {
            return Ok(());
        }
        // `whole_return_weight`, then from `whole_return_after` on every row's whole return.
        let learned = self.datasets[i].learned(self.whole_weight_at(i, self.episode));
        let y = if self.config.normalize_returns {
            let (norm, y) = standardize(&learned);
            self.datasets[i].norm = norm;
            y
        } else {
            learned.into_owned()
        };
        let ds = &self.datasets[i];
        self.ensembles[i].train_interruptible(&ds.x, &y, steps, &mut self.rng, it)?;
        Ok(())
    }

    /// The weight of the whole trajectory's return in what waypoint `j`'s models learn
    /// when its episode `e` is observed: 0 for the last waypoint (or rows without later
    /// returns), 1 once `whole_return_after` of its episodes are observed, else
    /// `whole_return_weight`.
    fn whole_weight_at(&self, j: usize, e: usize) -> f32 {
        let c = &self.config;
        if self.datasets[j].later_dim == 0 {
            0.0
        } else if e as f64 >= c.plan.whole_return_after * c.episodes_per_waypoint[j] as f64 {
            1.0
        } else {
            c.plan.whole_return_weight as f32
        }
    }

    /// The probability that the Thompson plan of waypoint `i`'s next episode flips its
    /// gripper: `thompson_gripper_flip_prob`, with `thompson_gripper_flip_myopic` times the
    /// prefix return's share of the target that episode joins (0 for the last waypoint and
    /// for a waypoint learned on the whole return), the last waypoint's at the full
    /// probability again with `thompson_gripper_flip_last`.
    fn thompson_flip_prob(&self, i: usize) -> f64 {
        let c = &self.config;
        let p = c.plan.thompson_gripper_flip_prob;
        if !c.plan.thompson_gripper_flip_myopic || p == 0.0 {
            return p;
        }
        if c.plan.thompson_gripper_flip_last && i + 1 == c.num_waypoints {
            return p;
        }
        if !self.learns_on_prefix(i) {
            return 0.0;
        }
        p * (1.0 - f64::from(self.whole_weight_at(i, self.episode)))
    }

    /// Whether waypoint `i` is learned on the return of its own prefix: every waypoint but
    /// the last, where only the prefix runs (no `execute_tail`) or `learn_on_prefix` cuts
    /// it out of the whole trajectory's segments.
    fn learns_on_prefix(&self, i: usize) -> bool {
        let p = self.config.plan;
        i + 1 < self.config.num_waypoints && (p.learn_on_prefix || !p.execute_tail)
    }

    /// The weight of the whole return in what waypoint `j`'s models were last trained on:
    /// at the episode observed last (a frozen waypoint: its last), so that a plan's "best
    /// seen so far" is the row of the highest target the models learned.
    fn trained_whole_weight(&self, j: usize) -> f32 {
        let last = if j == self.waypoint {
            self.episode.checked_sub(1)
        } else {
            self.config.episodes_per_waypoint[j].checked_sub(1)
        };
        last.map_or(0.0, |e| self.whole_weight_at(j, e))
    }

    /// Line 13 of Algorithm 1, then line 2 for the next waypoint: keep the current ensemble
    /// frozen and start a fresh one and an empty dataset for the next waypoint.
    fn freeze(&mut self) -> Result<()> {
        self.waypoint += 1;
        self.episode = 0;
        if !self.done() {
            let d = self.config.waypoint_dim();
            let dim = self.config.context_dim() + (self.waypoint + 1) * d;
            let e = Ensemble::new(self.config.ensemble.clone(), dim, &mut self.rng)?;
            self.ensembles.push(e);
            let mut data = Dataset::with_later(dim, later_dim(&self.config, self.waypoint));
            let plan = self.config.plan;
            if plan.execute_tail && plan.carry_tail_episodes {
                // Each episode of the last waypoint executed this one at the centre of its
                // box (normalised 0) with the gripper held: the same sample, one row wider;
                // with `learn_on_prefix`, its target the return it earned up to this
                // waypoint (the first of its later returns).
                let prev = &self.datasets[self.waypoint - 1];
                let mut row = Vec::with_capacity(dim);
                for (r, (x, &y)) in prev.x.chunks_exact(prev.input_dim).zip(&prev.y).enumerate() {
                    row.clear();
                    row.extend_from_slice(x);
                    let start = row.len();
                    row.resize(dim, 0.0);
                    if let Some(g) = self.config.gripper_index {
                        row[start + g] = x[prev.input_dim - d + g];
                    }
                    if prev.later_dim > 0 {
                        let later = &prev.later[r * prev.later_dim..(r + 1) * prev.later_dim];
                        data.push(&row, later[0], &later[1..]);
                    } else {
                        data.push(&row, y, &[]);
                    }
                }
            }
            self.datasets.push(data);
            if plan.carried_starts_trained() {
                // Trained on them now, so the waypoint's first plan samples its posterior.
                self.train_current(Interrupt::NEVER)?;
            }
        }
        Ok(())
    }

    /// The model inputs and scaled targets of samples for the current waypoint: `returns`
    /// has n entries, `contexts` n rows, `trajectories` n rows of `per` values (each
    /// checked as `observe` checks one). Refused, naming `returns`, where they would pass
    /// the dataset's limit or a scaled return overflows float32.
    fn sample_rows(
        &self,
        contexts: &[f64],
        trajectories: &[f64],
        per: usize,
        returns: &[f64],
        segments: Option<usize>,
    ) -> Result<Vec<SampleRow>> {
        let s = segments.unwrap_or(1);
        let (i, n, c) = (self.waypoint, returns.len() / s, self.config.context_dim());
        if self.datasets[i].len().saturating_add(n) > limits::MAX_DATASET_ROWS {
            return Err(invalid(
                "returns",
                format!(
                    "waypoint {i}'s dataset holds {} samples; {n} more would pass the engine's limit of {}",
                    self.datasets[i].len(),
                    limits::MAX_DATASET_ROWS
                ),
            ));
        }
        let mut rows = Vec::with_capacity(n);
        for (r, ret) in returns.chunks_exact(s).enumerate() {
            let ctx = self.normalized_context(&contexts[r * c..(r + 1) * c])?;
            let t = &trajectories[r * per..(r + 1) * per];
            let executed = self.check_trajectory(t, i + 1)?;
            let (target, later) = self
                .targets("returns", Returns::of_row(ret, segments), executed)
                .map_err(|e| at_index(e, r))?;
            rows.push((self.model_input(&ctx, t, i + 1), target, later));
        }
        Ok(rows)
    }

    /// Appends interactions to the current waypoint's dataset without training or
    /// advancing the schedule (e.g. demonstrations, or data gathered elsewhere).
    /// `contexts` is `n × context_dim`, `trajectories` `n × k × waypoint_dim` with
    /// `k >= current_waypoint + 1`, `returns` has `n` entries.
    pub fn add_samples(
        &mut self,
        contexts: &[f64],
        trajectories: &[f64],
        k: usize,
        returns: &[f64],
    ) -> Result<()> {
        self.add_samples_returns(contexts, trajectories, k, returns, None)
    }

    /// [`SequentialBandit::add_samples`] with `segments = Some(s)`: `returns` holds `n × s`
    /// values, each sample's segment returns (as [`SequentialBandit::observe_batch_returns`];
    /// what `learn_on_prefix` needs for a waypoint before the last).
    pub fn add_samples_returns(
        &mut self,
        contexts: &[f64],
        trajectories: &[f64],
        k: usize,
        returns: &[f64],
        segments: Option<usize>,
    ) -> Result<()> {
        if self.done() {
            return Err(invalid(
                "trajectories",
                "every waypoint is already learned and frozen",
            ));
        }
        let s = segments.unwrap_or(1);
        if s == 0 || returns.len() % s != 0 {
            return Err(invalid(
                "returns",
                format!(
                    "expected shape (n, {s}) (the segment returns of each sample), got {} values",
                    returns.len()
                ),
            ));
        }
        let n = returns.len() / s;
        let c = self.config.context_dim();
        let d = self.config.waypoint_dim();
        let i = self.waypoint;
        if contexts.len() != n * c {
            return Err(invalid(
                "contexts",
                format!("expected shape ({n}, {c}), got {} values", contexts.len()),
            ));
        }
        if k < i + 1 || trajectories.len() != n * k * d {
            return Err(invalid(
                "trajectories",
                format!(
                    "expected shape ({n}, k, {d}) with k >= {}, got {} values for k = {k}",
                    i + 1,
                    trajectories.len()
                ),
            ));
        }
        check_finite("contexts", contexts)?;
        check_finite("trajectories", trajectories)?;
        check_finite("returns", returns)?;
        // Every sample is checked (as `observe` checks one) before any is added.
        let rows = self.sample_rows(contexts, trajectories, k * d, returns, segments)?;
        for (x, target, later) in rows {
            self.datasets[i].push(&x, target, &later);
        }
        Ok(())
    }

    /// Predicted return of waypoint `j`'s ensemble for `(context, trajectory)` (at least
    /// `j + 1` waypoints): one value per member, in return units.
    pub fn predict_return(
        &self,
        j: usize,
        context: &[f64],
        trajectory: &[f64],
    ) -> Result<Vec<f64>> {
        if j >= self.ensembles.len() {
            return Err(invalid(
                "waypoint",
                format!(
                    "expected a started waypoint below {}, got {j}",
                    self.ensembles.len()
                ),
            ));
        }
        let ctx = self.normalized_context(context)?;
        self.check_trajectory(trajectory, j + 1)?;
        let x = self.model_input(&ctx, trajectory, j + 1);
        let p = self.ensembles[j].predict_members(&x, 1)?;
        let (mean, std) = if self.config.normalize_returns {
            self.datasets[j].norm
        } else {
            (0.0, 1.0)
        };
        Ok(p.iter()
            .map(|&v| (mean as f64 + std as f64 * v as f64) / self.config.return_scale)
            .collect())
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// A small, fast learner for synthetic problems (the authors' 10 × 2×128 is exercised
    /// by the Python tests and the speed benchmark).
    pub(super) fn config(
        ctx_dim: usize,
        wp_dim: usize,
        t: usize,
        episodes: Vec<usize>,
        seed: u64,
    ) -> BanditConfig {
        let mut c = BanditConfig::new(
            vec![-1.0; ctx_dim],
            vec![1.0; ctx_dim],
            vec![-1.0; wp_dim],
            vec![1.0; wp_dim],
            t,
        );
        c.episodes_per_waypoint = episodes;
        c.ensemble.n_members = 5;
        c.ensemble.hidden = vec![64, 64];
        c.random_episodes = 30;
        c.thompson_episodes = 10_000;
        c.noise_episodes = 10_000;
        c.reset_prob = 0.0;
        c.seed = seed;
        // The tests below were written for whole-trajectory plans without the tail; the
        // tail's own tests switch it on.
        c.plan = PlanConfig {
            joint_plan: true,
            ..PlanConfig::default()
        };
        c
    }

    pub(super) fn sq(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum()
    }

    /// Best waypoint of the one-waypoint problem: a known function of the context.
    fn best_one(c: &[f64]) -> Vec<f64> {
        vec![0.6 * c[0], 0.2 - 0.5 * c[1]]
    }

    #[test]
    fn chosen_waypoint_converges_to_the_contexts_optimum_and_regret_falls() {
        let mut b = SequentialBandit::new(config(2, 2, 1, vec![1000], 11)).unwrap();
        let mut ctx_rng = Pcg64::seed_from_u64(99);
        let mut regrets = Vec::new();
        for _ in 0..150 {
            let c: Vec<f64> = (0..2).map(|_| ctx_rng.random_range(-1.0..1.0)).collect();
            let plan = b.plan(&c, true).unwrap();
            let regret = sq(&plan.trajectory, &best_one(&c));
            b.observe(&c, &plan.trajectory, -regret).unwrap();
            regrets.push(regret);
        }
        let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
        let random = mean(&regrets[..30]);
        let early = mean(&regrets[30..60]);
        let late = mean(&regrets[120..]);
        assert!(
            late < 0.5 * early && late < 0.1 * random,
            "regret random {random:.3}, early {early:.3}, late {late:.3}"
        );
        // The greedy plan for unseen contexts lands near the known optimum.
        for _ in 0..10 {
            let c: Vec<f64> = (0..2).map(|_| ctx_rng.random_range(-0.9..0.9)).collect();
            let plan = b.plan(&c, false).unwrap();
            let err = sq(&plan.trajectory, &best_one(&c)).sqrt();
            assert!(
                err < 0.15,
                "context {c:?}: waypoint {:?}, optimum {:?}",
                plan.trajectory,
                best_one(&c)
            );
        }
    }

    pub(super) fn targets(c: f64) -> ([f64; 2], [f64; 2]) {
        ([0.5 * c, 0.3], [-0.4, 0.5 * c])
    }

    /// Waypoint 2 pays only once waypoint 1 is within 0.25 of its target.
    pub(super) fn two_step_return(c: f64, traj: &[f64]) -> f64 {
        let (a, b) = targets(c);
        let d1 = sq(&traj[..2], &a);
        let mut r = 1.0 - d1;
        if traj.len() >= 4 && d1.sqrt() < 0.25 {
            r += 2.0 * (1.0 - sq(&traj[2..4], &b));
        }
        r
    }

    #[test]
    fn two_waypoints_are_both_found_when_the_second_pays_only_after_the_first() {
        let mut b = SequentialBandit::new(config(1, 2, 2, vec![120, 150], 5)).unwrap();
        let mut ctx_rng = Pcg64::seed_from_u64(1);
        while !b.done() {
            let c = [ctx_rng.random_range(-1.0..1.0)];
            let plan = b.plan(&c, true).unwrap();
            assert_eq!(plan.num_waypoints, b.current_waypoint() + 1);
            let r = two_step_return(c[0], &plan.trajectory);
            b.observe(&c, &plan.trajectory, r).unwrap();
        }
        // Both found: the first waypoint inside the region where the second pays (0.25),
        // and the whole plan within 5 % of the best return (3) at every probe context, which
        // needs the second waypoint within about 0.27 of its target too.
        for k in 0..8 {
            let c = [-0.8 + 0.2 * k as f64];
            let plan = b.plan(&c, false).unwrap();
            assert_eq!(plan.num_waypoints, 2);
            let (a, t) = targets(c[0]);
            let e1 = sq(&plan.trajectory[..2], &a).sqrt();
            let e2 = sq(&plan.trajectory[2..], &t).sqrt();
            let r = two_step_return(c[0], &plan.trajectory);
            assert!(
                e1 < 0.25 && r > 2.85,
                "context {c:?}: {:?} vs {a:?} {t:?} (errors {e1:.3}, {e2:.3}, return {r:.3})",
                plan.trajectory
            );
        }
    }

    /// The first waypoint earns nothing itself (every choice returns 0), but the second pays
    /// twice as much when the first was below -0.4 (a pre-grasp pose that earns nothing now
    /// and makes the pull possible).
    fn flat_prefix_return(c: f64, traj: &[f64]) -> f64 {
        if traj.len() < 2 {
            return 0.0;
        }
        let pay = if traj[0] < -0.4 { 2.0 } else { 1.0 };
        pay * (1.0 - (traj[1] - 0.5 * c).powi(2))
    }

    /// Mean true return of the greedy plans of a learner trained on `flat_prefix_return`.
    fn flat_prefix_score(c: BanditConfig) -> f64 {
        let mut b = SequentialBandit::new(c).unwrap();
        let mut ctx_rng = Pcg64::seed_from_u64(7);
        while !b.done() {
            let c = [ctx_rng.random_range(-1.0..1.0)];
            let plan = b.plan(&c, true).unwrap();
            let r = flat_prefix_return(c[0], &plan.trajectory);
            b.observe(&c, &plan.trajectory, r).unwrap();
        }
        let probes: Vec<f64> = (0..9).map(|k| -0.8 + 0.2 * k as f64).collect();
        probes
            .iter()
            .map(|&c| flat_prefix_return(c, &b.plan(&[c], false).unwrap().trajectory))
            .sum::<f64>()
            / probes.len() as f64
    }

    #[test]
    fn a_first_waypoint_whose_own_return_is_flat_is_chosen_for_what_follows() {
        let mut paper_failed = 0;
        for seed in 0..4 {
            let mut c = config(1, 1, 2, vec![60, 150], seed);
            c.plan = PlanConfig::default();
            let paper = flat_prefix_score(c.clone());
            c.plan = PlanConfig {
                joint_plan: true,
                ..PlanConfig::default()
            };
            let joint = flat_prefix_score(c);
            // The best plan earns 2 on every probe.
            assert!(joint > 1.8, "seed {seed}: joint plans earn {joint:.3}");
            paper_failed += usize::from(paper < 1.5);
        }
        // The sequential learner keeps whichever first waypoint it met first.
        assert!(
            paper_failed >= 1,
            "the flat prefix did not trouble Algorithm 1"
        );
    }

    #[test]
    fn execute_tail_plans_the_rest_at_the_centre_holding_the_gripper_and_learns_the_prefix() {
        // Three waypoints of (x, gripper): the box of the gripper is [0, 2], its centre 1.
        let mut c = config(1, 2, 3, vec![20, 20, 20], 3);
        c.waypoint_low = vec![-1.0, 0.0];
        c.waypoint_high = vec![1.0, 2.0];
        c.gripper_index = Some(1);
        c.plan.execute_tail = true;
        c.plan.carry_tail_episodes = true;
        c.min_samples = 5;
        let mut b = SequentialBandit::new(c.clone()).unwrap();
        for e in 0..45 {
            let ctx = [0.1 * (e % 7) as f64 - 0.3];
            let plan = b.plan(&ctx, true).unwrap();
            let i = b.current_waypoint();
            assert_eq!(plan.num_waypoints, 3, "episode {e}");
            let t = &plan.trajectory;
            for j in i + 1..3 {
                // The centre of the box, the gripper as waypoint i commands it.
                assert_eq!(t[2 * j], 0.0, "episode {e}: {t:?}");
                assert!(
                    (t[2 * j + 1] - t[2 * i + 1]).abs() < 1e-12,
                    "episode {e}: {t:?}"
                );
            }
            if e == 10 {
                // A greedy plan mid-training executes the tail too.
                assert_eq!(b.plan(&ctx, false).unwrap().num_waypoints, 3);
            }
            b.observe(&ctx, t, -t[0].abs()).unwrap();
            // The reward model of waypoint i sees the waypoints up to i, nothing after.
            assert_eq!(b.datasets[i].input_dim, 1 + 2 * (i + 1));
            if e == 19 || e == 39 {
                // The next waypoint's data starts as this one's, each row extended by the
                // tail waypoint it executed (normalised: 0, the gripper as waypoint i's).
                let (prev, next) = (&b.datasets[i], &b.datasets[i + 1]);
                assert_eq!((prev.len(), next.len()), (20 * (i + 1), 20 * (i + 1)));
                assert_eq!(next.y, prev.y);
                for (p, n) in prev
                    .x
                    .chunks(prev.input_dim)
                    .zip(next.x.chunks(next.input_dim))
                {
                    assert_eq!(&n[..prev.input_dim], p);
                    assert_eq!(&n[prev.input_dim..], &[0.0, p[prev.input_dim - 1]]);
                }
                // Trained on them already: the new phase samples its posterior at once
                // (its 30 random episodes skipped).
                assert!(b.ensembles[i + 1].train_steps() > 0);
                assert!(matches!(b.next_phase(), Phase::Thompson(_)));
            }
        }
        c.plan.execute_tail = false;
        let mut off = SequentialBandit::new(c).unwrap();
        assert_eq!(off.plan(&[0.0], true).unwrap().num_waypoints, 1);
    }

    #[test]
    fn learn_on_prefix_learns_each_waypoint_on_its_prefix_and_carries_the_returns_up_to_the_next() {
        // Three waypoints of (x, gripper), the tail at the centre as with `execute_tail`.
        let mut c = config(1, 2, 3, vec![20, 20, 20], 4);
        c.waypoint_low = vec![-1.0, 0.0];
        c.waypoint_high = vec![1.0, 2.0];
        c.gripper_index = Some(1);
        c.plan.execute_tail = true;
        c.plan.carry_tail_episodes = true;
        c.plan.learn_on_prefix = true;
        c.min_samples = 5;
        c.return_scale = 0.5;
        let segments = |e: usize| [1.0 + e as f64, 10.0, 100.0 * e as f64];
        let mut b = SequentialBandit::new(c).unwrap();
        for e in 0..40 {
            let ctx = [0.1 * (e % 7) as f64 - 0.3];
            let plan = b.plan(&ctx, true).unwrap();
            let i = b.current_waypoint();
            assert_eq!(plan.num_waypoints, 3);
            let t = &plan.trajectory;
            if i < 2 {
                // A total cannot say what the prefix earned: refused, nothing changed.
                let before = b.clone();
                let err = b.observe(&ctx, t, 5.0).unwrap_err().to_string();
                assert!(
                    err.starts_with("ret: expected the return of each executed"),
                    "{err}"
                );
                assert_eq!(b, before);
                // More segments than executed waypoints neither.
                let err = b
                    .observe_returns(&ctx, t, Returns::Segments(&[1.0; 4]), Interrupt::NEVER)
                    .unwrap_err()
                    .to_string();
                assert!(err.contains("expected 1 to 3 segment returns"), "{err}");
                assert_eq!(b, before);
            }
            let s = segments(e % 20);
            b.observe_returns(&ctx, t, Returns::Segments(&s), Interrupt::NEVER)
                .unwrap();
            if e < 20 {
                // Waypoint 1's target: its own segment; kept: the returns up to 2 and 3.
                let d = &b.datasets[0];
                assert_eq!(d.y[e], (0.5 * s[0]) as f32);
                let later = &d.later[2 * e..2 * e + 2];
                assert_eq!(
                    later,
                    [
                        (0.5 * (s[0] + s[1])) as f32,
                        (0.5 * (s[0] + s[1] + s[2])) as f32
                    ]
                );
            }
            if e == 19 || e == 39 {
                let (prev, next) = (&b.datasets[i], &b.datasets[i + 1]);
                assert_eq!((prev.len(), next.len()), (20 * (i + 1), 20 * (i + 1)));
                for r in 0..prev.len() {
                    let (p, n) = (
                        &prev.x[r * prev.input_dim..(r + 1) * prev.input_dim],
                        &next.x[r * next.input_dim..(r + 1) * next.input_dim],
                    );
                    // The row extended by the tail it executed; its target the return it
                    // earned up to the new waypoint.
                    assert_eq!(&n[..prev.input_dim], p);
                    assert_eq!(&n[prev.input_dim..], &[0.0, p[prev.input_dim - 1]]);
                    assert_eq!(next.y[r], prev.later[r * prev.later_dim]);
                    assert_eq!(
                        next.later[r * next.later_dim..(r + 1) * next.later_dim],
                        prev.later[r * prev.later_dim + 1..(r + 1) * prev.later_dim]
                    );
                }
                assert_eq!(next.later_dim, 1 - i);
                // Not trained yet, and the random episodes are kept: the carried rows
                // never varied the new waypoint.
                assert_eq!(b.ensembles[i + 1].train_steps(), 0);
                assert_eq!(b.next_phase(), Phase::Random);
            }
        }
        // The last waypoint learns on the whole return: a total will do.
        assert_eq!(b.current_waypoint(), 2);
        let plan = b.plan(&[0.0], true).unwrap();
        b.observe(&[0.0], &plan.trajectory, 3.0).unwrap();
        assert_eq!(*b.datasets[2].y.last().unwrap(), 1.5);
        // A batch of segment returns records what single observations would.
        let mut one = b.clone();
        let mut batch = b.clone();
        let p = one.plan(&[0.2], true).unwrap();
        one.observe_returns(
            &[0.2],
            &p.trajectory,
            Returns::Segments(&[1.0, 2.0]),
            Interrupt::NEVER,
        )
        .unwrap();
        batch
            .observe_batch_returns(
                &[0.2],
                &p.trajectory,
                &[1.0, 2.0],
                Some(2),
                Interrupt::NEVER,
            )
            .unwrap();
        assert_eq!(one.datasets, batch.datasets);
        assert_eq!(*one.datasets[2].y.last().unwrap(), 1.5);
    }

    #[test]
    fn with_the_tail_executed_a_flat_prefix_is_learned_in_its_own_phase() {
        // `flat_prefix_return` pays nothing for the first waypoint alone. Executed with the
        // second at the centre (0), a first waypoint below -0.4 earns twice as much.
        for seed in 0..3 {
            let mut c = config(1, 1, 2, vec![60, 150], seed);
            c.plan = PlanConfig {
                joint_plan: false,
                execute_tail: true,
                carry_tail_episodes: false,
                ..PlanConfig::default()
            };
            let mut b = SequentialBandit::new(c).unwrap();
            let mut ctx_rng = Pcg64::seed_from_u64(7);
            while b.current_waypoint() == 0 {
                let ctx = [ctx_rng.random_range(-1.0..1.0)];
                let plan = b.plan(&ctx, true).unwrap();
                let r = flat_prefix_return(ctx[0], &plan.trajectory);
                b.observe(&ctx, &plan.trajectory, r).unwrap();
            }
            // Frozen after its own phase, the first waypoint is already the one that pays.
            for k in 0..5 {
                let w = b.plan(&[-0.8 + 0.4 * k as f64], false).unwrap().trajectory[0];
                assert!(w < -0.4, "seed {seed}: first waypoint {w:.3}");
            }
        }
    }

    #[test]
    fn carried_skips_random_starts_the_carried_phase_trained_and_sampling() {
        // Two waypoints of (x); the first segment's return is the waypoint's nearness to
        // 0.5, the second's 1.
        let mut c = config(1, 1, 2, vec![20, 20], 3);
        c.random_episodes = 6;
        c.plan.execute_tail = true;
        c.plan.carry_tail_episodes = true;
        c.plan.learn_on_prefix = true;
        c.min_samples = 5;
        let mut skip = c.clone();
        skip.plan.carried_skips_random = true;
        let (mut keep, mut skip) = (
            SequentialBandit::new(c).unwrap(),
            SequentialBandit::new(skip).unwrap(),
        );
        for e in 0..20 {
            let ctx = [0.1 * (e % 7) as f64 - 0.3];
            for l in [&mut keep, &mut skip] {
                // The first phase is the same: its random episodes are not skipped.
                assert_eq!(l.next_phase() == Phase::Random, e < 6, "episode {e}");
                let plan = l.plan(&ctx, true).unwrap();
                let r = -(plan.trajectory[0] - 0.5).abs();
                l.observe_returns(
                    &ctx,
                    &plan.trajectory,
                    Returns::Segments(&[r, 1.0]),
                    Interrupt::NEVER,
                )
                .unwrap();
            }
        }
        assert_eq!((keep.current_waypoint(), skip.current_waypoint()), (1, 1));
        // The same carried rows and targets in both …
        let (k, s) = (&keep.datasets[1], &skip.datasets[1]);
        assert_eq!((&k.x, &k.y, &k.later), (&s.x, &s.y, &s.later));
        assert_eq!(skip.datasets[1].len(), 20);
        // … but only with the setting is the new ensemble trained on them at the freeze
        // and the posterior sampled from the first interaction.
        assert_eq!(keep.ensembles[1].train_steps(), 0);
        assert_eq!(keep.next_phase(), Phase::Random);
        assert!(skip.ensembles[1].train_steps() > 0);
        assert!(matches!(skip.next_phase(), Phase::Thompson(_)));
        let ctx = [0.0];
        let plan = skip.plan(&ctx, true).unwrap();
        assert!(matches!(skip.last_phase(), Phase::Thompson(_)));
        assert_eq!(plan.num_waypoints, 2);
    }

    #[test]
    fn whole_return_after_learns_a_flat_prefix_on_the_whole_return_from_that_point() {
        // The first segment pays nothing anywhere (a flat prefix); the second pays twice as
        // much after a first waypoint below -0.4 (`flat_prefix_return`, the tail at 0).
        let mut misses = 0;
        for seed in 0..3 {
            let mut c = config(1, 1, 2, vec![60, 150], seed);
            c.plan = PlanConfig {
                execute_tail: true,
                carry_tail_episodes: true,
                learn_on_prefix: true,
                whole_return_after: 0.5,
                ..PlanConfig::default()
            };
            let mut prefix_only = c.clone();
            prefix_only.plan.whole_return_after = 1.0;
            let (mut b, mut p) = (
                SequentialBandit::new(c).unwrap(),
                SequentialBandit::new(prefix_only).unwrap(),
            );
            let mut ctx_rng = Pcg64::seed_from_u64(7);
            while b.current_waypoint() == 0 {
                let ctx = [ctx_rng.random_range(-1.0..1.0)];
                for l in [&mut b, &mut p] {
                    let plan = l.plan(&ctx, true).unwrap();
                    let r = flat_prefix_return(ctx[0], &plan.trajectory);
                    let (e, ds) = (l.episode, &l.datasets[0]);
                    // The targets last trained on: the prefix's (all 0) before episode 30 of
                    // 60, the whole return's (1 to 2) once episode 30 is observed; with 1,
                    // never.
                    let whole = e > 30 && l.config.plan.whole_return_after < 1.0;
                    assert_eq!(ds.norm.0 > 0.5, whole, "seed {seed}, episode {e}");
                    l.observe_returns(
                        &ctx,
                        &plan.trajectory,
                        Returns::Segments(&[0.0, r]),
                        Interrupt::NEVER,
                    )
                    .unwrap();
                }
            }
            // Frozen, the first waypoint is the one that pays.
            for k in 0..5 {
                let w = b.plan(&[-0.8 + 0.4 * k as f64], false).unwrap().trajectory[0];
                assert!(w < -0.4, "seed {seed}: first waypoint {w:.3}");
            }
            let w = p.plan(&[0.0], false).unwrap().trajectory[0];
            misses += usize::from(w >= -0.4);
        }
        // On its prefix alone, the flat first segment leaves the waypoint wherever the
        // search happens to stop.
        assert!(misses > 0, "the prefix-only learner found it on every seed");
    }

    #[test]
    fn thompson_gripper_flip_prob_flips_the_learned_waypoints_gripper() {
        let mk = |p: f64| {
            let mut c = config(1, 2, 1, vec![60], 5);
            c.gripper_index = Some(1);
            c.plan.thompson_gripper_flip_prob = p;
            let mut b = SequentialBandit::new(c).unwrap();
            let mut plans = Vec::new();
            for e in 0..40 {
                let ctx = [0.04 * e as f64 - 0.8];
                let plan = b.plan(&ctx, true).unwrap();
                let phase = b.last_phase();
                b.observe(&ctx, &plan.trajectory, -plan.trajectory[0].powi(2))
                    .unwrap();
                plans.push((phase, plan.trajectory));
            }
            plans
        };
        let (never, always) = (mk(0.0), mk(1.0));
        // The random episodes are the same; the first Thompson plan is the same waypoint
        // with its gripper command flipped (the draw comes after the maximisation).
        let t = never
            .iter()
            .position(|(phase, _)| matches!(phase, Phase::Thompson(_)))
            .expect("a Thompson-sampling episode");
        assert_eq!(never[..t], always[..t]);
        let (first, flipped) = (&never[t], &always[t]);
        assert!(
            matches!(first.0, Phase::Thompson(_)) && first.0 == flipped.0,
            "{first:?} {flipped:?}"
        );
        assert_eq!(flipped.1[0], first.1[0]);
        assert!(
            (flipped.1[1] + first.1[1]).abs() < 1e-12,
            "{first:?} {flipped:?}"
        );
        assert!(first.1[1].abs() > 1e-6);
    }

    #[test]
    fn thompson_gripper_flip_myopic_flips_only_where_the_target_is_a_prefix_return() {
        let mk = |plan: PlanConfig, t: usize| {
            let mut c = config(1, 2, t, vec![20; t], 3);
            c.gripper_index = Some(1);
            c.plan = PlanConfig {
                thompson_gripper_flip_prob: 0.5,
                thompson_gripper_flip_myopic: true,
                ..plan
            };
            SequentialBandit::new(c).unwrap()
        };
        let tail = PlanConfig {
            joint_plan: true,
            execute_tail: true,
            carry_tail_episodes: true,
            learn_on_prefix: true,
            whole_return_after: 0.5,
            whole_return_weight: 0.25,
            ..PlanConfig::default()
        };
        // Waypoint 1 of 2 on its prefix: the prefix's share of the target, 0.75, until
        // `whole_return_after` (10 of 20 episodes) switches it to the whole return.
        let mut b = mk(tail, 2);
        let mut seen = Vec::new();
        for e in 0..20 {
            seen.push(b.thompson_flip_prob(0));
            let ctx = [0.05 * e as f64];
            let plan = b.plan(&ctx, true).unwrap();
            let r = -plan.trajectory[0].powi(2);
            b.observe_returns(
                &ctx,
                &plan.trajectory,
                Returns::Segments(&[r, 1.0]),
                Interrupt::NEVER,
            )
            .unwrap();
        }
        assert_eq!(seen[..10], [0.375; 10]);
        assert_eq!(seen[10..], [0.0; 10]);
        // The last waypoint learns the whole return: no flip.
        assert_eq!(b.current_waypoint(), 1);
        assert_eq!(b.thompson_flip_prob(1), 0.0);
        // The paper's planner learns waypoint 1 of 2 on its prefix alone; a learner that
        // runs the tail without `learn_on_prefix` learns the whole return.
        assert_eq!(mk(PlanConfig::default(), 2).thompson_flip_prob(0), 0.5);
        let whole = PlanConfig {
            learn_on_prefix: false,
            ..tail
        };
        assert_eq!(mk(whole, 2).thompson_flip_prob(0), 0.0);
        // Off, every Thompson plan draws at the full probability.
        let mut every = mk(tail, 2);
        every.config.plan.thompson_gripper_flip_myopic = false;
        assert_eq!(every.thompson_flip_prob(0), 0.5);
        assert_eq!(mk(tail, 1).thompson_flip_prob(0), 0.0);
    }

    #[test]
    fn thompson_gripper_flip_last_flips_the_last_waypoint_at_the_full_probability() {
        let mk = |t: usize, myopic: bool, last: bool| {
            let mut c = config(1, 2, t, vec![20; t], 3);
            c.gripper_index = Some(1);
            c.plan = PlanConfig {
                joint_plan: true,
                execute_tail: true,
                carry_tail_episodes: true,
                learn_on_prefix: true,
                whole_return_after: 0.5,
                whole_return_weight: 0.25,
                thompson_gripper_flip_prob: 0.5,
                thompson_gripper_flip_myopic: myopic,
                thompson_gripper_flip_last: last,
                ..PlanConfig::default()
            };
            SequentialBandit::new(c).unwrap()
        };
        // The last waypoint (of 2, and a task's only one) flips at the full probability;
        // an earlier one keeps the myopic share (0.75 of 0.5 on its prefix target).
        assert_eq!(mk(2, true, true).thompson_flip_prob(1), 0.5);
        assert_eq!(mk(1, true, true).thompson_flip_prob(0), 0.5);
        assert_eq!(mk(2, true, true).thompson_flip_prob(0), 0.375);
        // Without it the myopic rule gives the last waypoint none; without the myopic rule
        // every waypoint flips at the full probability either way.
        assert_eq!(mk(2, true, false).thompson_flip_prob(1), 0.0);
        for last in [false, true] {
            assert_eq!(mk(2, false, last).thompson_flip_prob(0), 0.5);
            assert_eq!(mk(2, false, last).thompson_flip_prob(1), 0.5);
        }
        // At probability 0 nothing is drawn, with or without it.
        let mut zero = mk(2, true, true);
        zero.config.plan.thompson_gripper_flip_prob = 0.0;
        assert_eq!(zero.thompson_flip_prob(1), 0.0);
    }

    #[test]
    fn thompson_gripper_flip_myopic_leaves_a_last_waypoint_as_without_flips() {
        let run = |p: f64, myopic: bool| {
            let mut c = config(1, 2, 1, vec![60], 5);
            c.gripper_index = Some(1);
            c.plan.thompson_gripper_flip_prob = p;
            c.plan.thompson_gripper_flip_myopic = myopic;
            let mut b = SequentialBandit::new(c).unwrap();
            for e in 0..40 {
                let ctx = [0.04 * e as f64 - 0.8];
                let plan = b.plan(&ctx, true).unwrap();
                b.observe(&ctx, &plan.trajectory, -plan.trajectory[0].powi(2))
                    .unwrap();
            }
            b.to_bytes().unwrap()
        };
        // No draw at all: the same learner, bit for bit, as one that never flips (its
        // stored setting aside).
        let mut never = SequentialBandit::from_bytes(&run(0.0, false)).unwrap();
        let myopic = SequentialBandit::from_bytes(&run(1.0, true)).unwrap();
        never.config.plan = myopic.config.plan;
        assert_eq!(never, myopic);
        assert_ne!(run(1.0, false), run(0.0, false));
    }

    #[test]
    fn tried_near_asks_for_the_same_gripper_side_within_the_radius_in_every_other_coordinate() {
        // Rows of [context, waypoint (x, y, gripper)].
        let mut data = Dataset::with_later(4, 0);
        data.push(&[0.9, 0.2, -0.3, 0.5], 1.0, &[]);
        data.push(&[-0.9, -0.6, 0.6, -0.5], 1.0, &[]);
        let at = |w: &[f64]| data.tried_near(w, (2, 0.0));
        assert!(at(&[0.25, -0.35, 0.1]));
        assert!(at(&[0.2 + TRIED_RADIUS, -0.3 - TRIED_RADIUS, 1.0]));
        assert!(!at(&[0.2, -0.3, -0.1]), "the other side of the gripper");
        assert!(!at(&[0.31, -0.3, 0.5]), "x beyond the radius");
        assert!(!at(&[0.2, -0.41, 0.5]), "y beyond the radius");
        assert!(at(&[-0.6, 0.6, -1.0]));
        // The split between the sides is where workspace 0 lies.
        assert!(!data.tried_near(&[0.2, -0.3, 0.7], (2, 0.6)));
        assert!(!Dataset::with_later(4, 0).tried_near(&[0.0, 0.0, 0.0], (2, 0.0)));
    }

    /// A one-waypoint learner over (x, y, gripper) that flips every Thompson plan's gripper
    /// (`thompson_gripper_flip_prob` = 1) after 15 random episodes, with `set` applied.
    fn flip_learner(set: impl FnOnce(&mut PlanConfig)) -> SequentialBandit {
        let mut c = config(1, 3, 1, vec![80], 5);
        c.gripper_index = Some(2);
        c.random_episodes = 15;
        c.plan.thompson_gripper_flip_prob = 1.0;
        set(&mut c.plan);
        SequentialBandit::new(c).unwrap()
    }

    #[test]
    fn thompson_gripper_flip_untried_keeps_a_flip_only_where_the_other_side_is_new() {
        let run = |untried: bool| {
            let mut b = flip_learner(|plan| plan.thompson_gripper_flip_untried = untried);
            let (mut plans, mut kept, mut blocked) = (Vec::new(), 0, 0);
            for e in 0..60 {
                let ctx = [0.03 * e as f64 - 0.9];
                let plan = b.plan(&ctx, true).unwrap();
                if untried && matches!(b.last_phase(), Phase::Thompson(_)) {
                    let w = &plan.trajectory;
                    let flip = b.gripper_command_flipped(w, 0).unwrap();
                    let split = b.gripper_sign_split().unwrap();
                    // Kept: the plan's side was new there; blocked: the other side was not.
                    if !b.datasets[0].tried_near(w, split) {
                        kept += 1;
                    } else {
                        assert!(b.datasets[0].tried_near(&flip, split), "{w:?}");
                        blocked += 1;
                    }
                }
                let r = -(plan.trajectory[0] - 0.3).powi(2) - plan.trajectory[1].powi(2);
                b.observe(&ctx, &plan.trajectory, r).unwrap();
                plans.push(plan.trajectory);
            }
            (plans, kept, blocked)
        };
        let (always, _, _) = run(false);
        let (untried, kept, blocked) = run(true);
        // The same draws: the random episodes and the first Thompson plan (nothing of
        // the other side near it yet) are the same; later flips are kept only where new.
        assert_eq!(always[..16], untried[..16]);
        assert!(kept >= 1 && blocked >= 1, "kept {kept}, blocked {blocked}");
        assert_ne!(always, untried);
    }

    #[test]
    fn side_shown_worse_asks_for_three_rows_of_the_side_no_better_than_the_other() {
        // Rows of [context, waypoint (x, y, gripper)]; later returns [segment, whole].
        let rows = |closed: &[f32], open: &[f32]| {
            let mut data = Dataset::with_later(4, 2);
            for &v in closed {
                data.push(&[0.0, 0.1, 0.1, 0.5], 0.0, &[0.0, v]);
            }
            for &v in open {
                data.push(&[0.0, 0.15, 0.05, -0.5], 9.0, &[9.0, v]);
            }
            // Far from the place: never counted.
            data.push(&[0.0, 0.9, 0.9, 0.5], 0.0, &[0.0, -9.0]);
            data
        };
        let closed = [0.12, 0.08, 1.0];
        let worse = |data: &Dataset| data.side_shown_worse(&closed, (2, 0.0));
        assert!(
            !worse(&rows(&[1.0, 1.0], &[2.0])),
            "two rows of the side are no evidence"
        );
        assert!(worse(&rows(&[1.0, 1.0, 1.0], &[2.0])));
        assert!(worse(&rows(&[2.0, 2.0, 2.0], &[2.0])), "equal is no better");
        assert!(!worse(&rows(&[2.0, 2.0, 2.5], &[2.0, 2.0])));
        // The whole return decides, not the prefix target (9 on the open rows).
        assert!(!worse(&rows(&[3.0, 3.0, 3.0], &[2.0])));
        assert!(
            worse(&rows(&[3.0, 3.0, 3.0], &[])),
            "no row of the other side near"
        );
        // Without later returns the targets decide.
        let mut data = Dataset::with_later(4, 0);
        for v in [1.0, 1.0, 1.0] {
            data.push(&[0.0, 0.1, 0.1, 0.5], v, &[]);
        }
        data.push(&[0.0, 0.1, 0.1, -0.5], 0.5, &[]);
        assert!(!data.side_shown_worse(&closed, (2, 0.0)));
        assert!(
            !data.side_shown_worse(&[0.1, 0.1, -1.0], (2, 0.0)),
            "one open row"
        );
        // The split between the sides is where workspace 0 lies: all four below 0.6.
        assert!(data.side_shown_worse(&[0.1, 0.1, -1.0], (2, 0.6)));
    }

    #[test]
    fn thompson_gripper_flip_until_worse_drops_a_flip_only_where_its_side_scored_no_better() {
        // The return prefers an open gripper (below 0): flips to closed are shown worse.
        let run = |until_worse: bool| {
            let mut b = flip_learner(|plan| plan.thompson_gripper_flip_until_worse = until_worse);
            let (mut plans, mut alternative_worse) = (Vec::new(), 0);
            for e in 0..60 {
                let ctx = [0.03 * e as f64 - 0.9];
                let plan = b.plan(&ctx, true).unwrap();
                if until_worse && matches!(b.last_phase(), Phase::Thompson(_)) {
                    // Every Thompson plan is flipped unless the flip was shown worse: a
                    // side shown worse runs only where the other one was shown worse too.
                    let (w, split) = (&plan.trajectory, b.gripper_sign_split().unwrap());
                    let other = b.gripper_command_flipped(w, 0).unwrap();
                    let data = &b.datasets[0];
                    assert!(
                        !data.side_shown_worse(w, split) || data.side_shown_worse(&other, split),
                        "{w:?}"
                    );
                    alternative_worse += usize::from(data.side_shown_worse(&other, split));
                }
                let t = &plan.trajectory;
                let r = -(t[0] - 0.3).powi(2) - t[1].powi(2) - f64::from(t[2] > 0.0);
                b.observe(&ctx, t, r).unwrap();
                plans.push(plan.trajectory);
            }
            (plans, alternative_worse)
        };
        let (always, _) = run(false);
        let (gated, alternative_worse) = run(true);
        // The same draws: the two runs part only where the gate drops a flip.
        assert_eq!(always[..16], gated[..16]);
        assert!(alternative_worse >= 1);
        assert_ne!(always, gated);
    }

    /// A one-waypoint learner with `thompson_gripper_sides` as given, after 60 observed
    /// episodes in two contexts: at +0.5 a gripper below 0 earns 3 (the best rows) and one
    /// above 0 earns 0; at -0.5 below 0 earns 0 and above 0 earns 2; a valley of -2 at 0
    /// between in both. One maximiser start: the best row, below 0.
    fn two_sided_learner(sides: bool) -> SequentialBandit {
        let mut c = config(1, 2, 1, vec![100], 3);
        c.gripper_index = Some(1);
        c.plan.thompson_gripper_sides = sides;
        c.n_starts = 1;
        c.random_starts = 0;
        c.random_episodes = 60;
        let mut b = SequentialBandit::new(c).unwrap();
        for e in 0..60 {
            let ctx = [if e % 2 == 0 { 0.5 } else { -0.5 }];
            let (x, f) = (0.1 * (e % 21) as f64 - 1.0, (e % 7) as f64 / 6.0);
            let (g, r) = match (e / 2) % 3 {
                0 => (-1.0 + 0.7 * f, if ctx[0] > 0.0 { 3.0 } else { 0.0 }),
                1 => (0.2 * f - 0.1, -2.0),
                _ => (0.3 + 0.7 * f, if ctx[0] > 0.0 { 0.0 } else { 2.0 }),
            };
            b.plan(&ctx, true).unwrap();
            b.observe(&ctx, &[x, g], r).unwrap();
        }
        b
    }

    #[test]
    fn thompson_gripper_sides_takes_the_side_the_sampled_member_scores_higher() {
        let (mut one, mut both) = (two_sided_learner(false), two_sided_learner(true));
        assert!(matches!(one.next_phase(), Phase::Thompson(_)));
        for _ in 0..3 {
            let ctx = [-0.5];
            let (a, b) = (
                one.plan(&ctx, true).unwrap(),
                both.plan(&ctx, true).unwrap(),
            );
            let k = match (one.last_phase(), both.last_phase()) {
                (Phase::Thompson(k), Phase::Thompson(m)) if k == m => k,
                other => panic!("expected the same sampled member, got {other:?}"),
            };
            // Started from the best row, the one-sided plan stays below the valley; the
            // two-sided plan takes the side the member scores higher in this context.
            assert!(a.trajectory[1] < 0.0, "{a:?}");
            assert!(b.trajectory[1] > 0.0, "{b:?}");
            let value = |l: &SequentialBandit, w: &[f64]| {
                let x: Vec<f32> = [-0.5].iter().chain(w).map(|&v| v as f32).collect();
                l.ensembles[0].predict(Head::Member(k), &x, 1).unwrap()[0]
            };
            assert!(value(&both, &b.trajectory) > value(&both, &a.trajectory));
            one.observe(&ctx, &a.trajectory, 0.0).unwrap();
            both.observe(&ctx, &b.trajectory, 2.0).unwrap();
        }
    }

    #[test]
    fn thompson_gripper_sides_changes_nothing_without_a_gripper_on_both_sides_of_0() {
        let run = |sides: bool, gripper: Option<usize>, low: f64| {
            let mut c = config(1, 2, 1, vec![50], 5);
            c.gripper_index = gripper;
            c.waypoint_low[1] = low;
            c.plan.thompson_gripper_sides = sides;
            let mut b = SequentialBandit::new(c).unwrap();
            for e in 0..40 {
                let ctx = [0.04 * e as f64 - 0.8];
                let plan = b.plan(&ctx, true).unwrap();
                b.observe(&ctx, &plan.trajectory, -plan.trajectory[0].powi(2))
                    .unwrap();
            }
            let mut b = SequentialBandit::from_bytes(&b.to_bytes().unwrap()).unwrap();
            b.config.plan.thompson_gripper_sides = false;
            b
        };
        assert_eq!(run(true, None, -1.0), run(false, None, -1.0));
        assert_eq!(run(true, Some(1), 0.0), run(false, Some(1), 0.0));
        assert_ne!(run(true, Some(1), -1.0), run(false, Some(1), -1.0));
    }

    #[test]
    fn gripper_flip_starts_add_the_first_start_with_its_gripper_flipped() {
        let mk = |flip: bool, gripper: Option<usize>| {
            let mut c = config(1, 2, 2, vec![20, 20], 4);
            c.gripper_index = gripper;
            c.plan.gripper_flip_starts = flip;
            let mut b = SequentialBandit::new(c).unwrap();
            for e in 0..6 {
                let ctx = [0.1 * e as f64];
                let p = b.plan(&ctx, true).unwrap();
                b.observe(&ctx, &p.trajectory, p.trajectory[0]).unwrap();
            }
            b
        };
        let (off, on) = (mk(false, Some(1)), mk(true, Some(1)));
        assert_eq!(off.datasets, on.datasets);
        let rng = || Pcg64::seed_from_u64(9);
        let (a, b) = (off.starts(0, &mut rng()), on.starts(0, &mut rng()));
        // The same draws, then the first (the best waypoint seen) with its gripper flipped.
        assert_eq!(b.len(), a.len() + 1);
        assert_eq!(b[..a.len()], a[..]);
        assert_eq!(b[a.len()][0], a[0][0]);
        assert!(
            (b[a.len()][1] + a[0][1]).abs() < 1e-12,
            "{:?} {:?}",
            b[a.len()],
            a[0]
        );
        // A joint plan: one flip per waypoint of the one-at-a-time plan.
        let (a, b) = (
            off.joint_starts(0, &[0.25, 0.5], &mut rng()),
            on.joint_starts(0, &[0.25, 0.5], &mut rng()),
        );
        assert_eq!(b.len(), a.len() + 1);
        assert_eq!(b[..a.len()], a[..]);
        assert_eq!(b[a.len()], vec![0.25, -0.5]);
        let seq = [0.25, 0.5, -0.25, -0.75];
        assert_eq!(
            on.gripper_flipped(&seq, 1),
            Some(vec![0.25, 0.5, -0.25, 0.75])
        );
        // A flip in workspace units, clipped to the box: a gripper box of [0, 2] (centre 1)
        // sends a command of 0.5 (normalised -0.5) to -0.5, below the box: normalised -1.
        let mut wide = on.clone();
        wide.config.waypoint_low[1] = 0.0;
        wide.config.waypoint_high[1] = 2.0;
        assert_eq!(
            wide.gripper_flipped(&[0.25, -0.5], 0),
            Some(vec![0.25, -1.0])
        );
        // Without a gripper coordinate there is nothing to flip.
        let none = mk(true, None);
        assert_eq!(none.starts(0, &mut rng()), off.starts(0, &mut rng()));
        assert_eq!(none.gripper_flipped(&seq, 1), None);
    }

    #[test]
    fn whole_return_weight_blends_the_prefix_and_the_whole_return() {
        // Rows: (target, whole return) = (1, 3), (2, 0), (0.5, 2.5).
        let mut ds = Dataset::with_later(1, 1);
        for (y, whole) in [(1.0, 3.0), (2.0, 0.0), (0.5, 2.5)] {
            ds.push(&[0.0], y, &[whole]);
        }
        assert_eq!(&*ds.learned(0.0), &[1.0, 2.0, 0.5]);
        assert_eq!(&*ds.learned(1.0), &[3.0, 0.0, 2.5]);
        assert_eq!(&*ds.learned(0.5), &[2.0, 1.0, 1.5]);
        assert_eq!(&*ds.learned(0.25), &[1.5, 1.5, 1.0]);
        // The best row follows what is learned (the first of equals at 0.25).
        assert_eq!(
            [0.0, 0.25, 0.5, 1.0].map(|w| ds.best_row(w)),
            [Some(1), Some(0), Some(0), Some(0)]
        );
        // Without later returns (the last waypoint) there is nothing to blend.
        let mut last = Dataset::with_later(1, 0);
        last.push(&[0.0], 1.0, &[]);
        assert_eq!(&*last.learned(0.5), &[1.0]);

        // On a flat prefix (`flat_prefix_return`: the first segment pays 0 everywhere), a
        // weight of 0.5 from the first episode on, no switch: the targets are half the whole
        // return from the first training on, and the frozen first waypoint is the one that
        // pays on every seed.
        for seed in 0..3 {
            let mut c = config(1, 1, 2, vec![60, 150], seed);
            c.plan = PlanConfig {
                execute_tail: true,
                carry_tail_episodes: true,
                learn_on_prefix: true,
                whole_return_weight: 0.5,
                ..PlanConfig::default()
            };
            let mut b = SequentialBandit::new(c).unwrap();
            let mut ctx_rng = Pcg64::seed_from_u64(7);
            while b.current_waypoint() == 0 {
                let ctx = [ctx_rng.random_range(-1.0..1.0)];
                let plan = b.plan(&ctx, true).unwrap();
                let r = flat_prefix_return(ctx[0], &plan.trajectory);
                b.observe_returns(
                    &ctx,
                    &plan.trajectory,
                    Returns::Segments(&[0.0, r]),
                    Interrupt::NEVER,
                )
                .unwrap();
                let ds = &b.datasets[0];
                if b.current_waypoint() == 0 && ds.len() > b.config.min_samples {
                    let half: Vec<f32> = ds.later.iter().map(|w| 0.5 * w).collect();
                    assert_eq!(ds.norm.0, standardize(&half).0 .0, "seed {seed}");
                    assert!(ds.norm.0 > 0.25, "seed {seed}: mean target {}", ds.norm.0);
                }
            }
            for k in 0..5 {
                let w = b.plan(&[-0.8 + 0.4 * k as f64], false).unwrap().trajectory[0];
                assert!(w < -0.4, "seed {seed}: first waypoint {w:.3}");
            }
        }
    }

    pub(super) fn run(b: &mut SequentialBandit, episodes: usize, ctx_seed: u64) -> Vec<Vec<f64>> {
        let mut ctx_rng = Pcg64::seed_from_u64(ctx_seed);
        let mut plans = Vec::new();
        for _ in 0..episodes {
            let c = [ctx_rng.random_range(-1.0..1.0)];
            let plan = b.plan(&c, true).unwrap();
            let r = two_step_return(c[0], &plan.trajectory);
            b.observe(&c, &plan.trajectory, r).unwrap();
            plans.push(plan.trajectory);
        }
        plans
    }

    #[test]
    fn same_seed_gives_bit_identical_plans() {
        let mk = |seed| SequentialBandit::new(config(1, 2, 2, vec![40, 40], seed)).unwrap();
        let (mut a, mut b, mut c) = (mk(3), mk(3), mk(4));
        let pa = run(&mut a, 60, 8);
        let pb = run(&mut b, 60, 8);
        let pc = run(&mut c, 60, 8);
        assert_eq!(pa, pb);
        assert_ne!(pa, pc);
        assert_eq!(a.to_bytes().unwrap(), b.to_bytes().unwrap());
    }

    #[test]
    fn frozen_waypoints_do_not_change_after_switch() {
        for joint_plan in [false, true] {
            let mut c = config(1, 2, 2, vec![50, 100], 9);
            c.plan = PlanConfig {
                joint_plan,
                ..PlanConfig::default()
            };
            let mut b = SequentialBandit::new(c).unwrap();
            run(&mut b, 50, 3);
            assert_eq!(b.current_waypoint(), 1);
            let frozen = b.ensembles[0].clone();
            let before = b.plan(&[0.4], false).unwrap().trajectory[..2].to_vec();
            run(&mut b, 40, 4);
            assert_eq!(b.ensembles[0], frozen);
            let after = b.plan(&[0.4], false).unwrap().trajectory[..2].to_vec();
            // Algorithm 1 plans a frozen waypoint from its frozen ensemble alone; a joint
            // plan re-chooses it on the ensemble being learned (which changed).
            assert_eq!(before == after, !joint_plan, "joint_plan {joint_plan}");
        }
    }

    #[test]
    fn greedy_plans_are_a_pure_function_of_learner_and_context() {
        let mut b = SequentialBandit::new(config(1, 2, 2, vec![40, 40], 2)).unwrap();
        run(&mut b, 60, 5);
        let before = b.clone();
        let p1 = b.plan(&[0.1], false).unwrap();
        let p2 = b.plan(&[0.1], false).unwrap();
        let p3 = b.plan(&[-0.6], false).unwrap();
        assert_eq!(p1, p2);
        assert_ne!(p1.trajectory, p3.trajectory);
        assert_eq!(b, before);
    }

    #[test]
    fn seeded_plans_leave_the_learner_unchanged_and_repeat() {
        let mut b = SequentialBandit::new(config(1, 2, 2, vec![40, 40], 2)).unwrap();
        run(&mut b, 50, 5);
        let before = b.clone();
        let a = b.plan_seeded(&[0.2], true, 7).unwrap();
        let c = b.plan_seeded(&[0.2], true, 7).unwrap();
        assert_eq!(a, c);
        assert_eq!(b, before);
    }

    #[test]
    fn returns_in_the_thousands_are_learned_once_standardised() {
        // The one-waypoint problem with returns 5000 - 1000 * regret: without
        // standardisation the networks would spend hundreds of episodes reaching the offset.
        let mut b = SequentialBandit::new(config(2, 2, 1, vec![1000], 11)).unwrap();
        let mut ctx_rng = Pcg64::seed_from_u64(99);
        let mut regrets = Vec::new();
        for _ in 0..120 {
            let c: Vec<f64> = (0..2).map(|_| ctx_rng.random_range(-1.0..1.0)).collect();
            let plan = b.plan(&c, true).unwrap();
            let regret = sq(&plan.trajectory, &best_one(&c));
            b.observe(&c, &plan.trajectory, 5000.0 - 1000.0 * regret)
                .unwrap();
            regrets.push(regret);
        }
        let late: f64 = regrets[90..].iter().sum::<f64>() / 30.0;
        let random: f64 = regrets[..30].iter().sum::<f64>() / 30.0;
        assert!(late < 0.1 * random, "random {random:.3}, late {late:.3}");
        // Predictions come back in return units.
        let c = [0.3, -0.2];
        let p = b.predict_return(0, &c, &best_one(&c)).unwrap();
        let mean = p.iter().sum::<f64>() / p.len() as f64;
        assert!((mean - 5000.0).abs() < 150.0, "{p:?}");
    }

    #[test]
    fn schedule_follows_its_phases() {
        let mut c = config(1, 2, 1, vec![30], 0);
        c.random_episodes = 5;
        c.thompson_episodes = 10;
        c.noise_episodes = 15;
        c.min_samples = 3;
        let mut b = SequentialBandit::new(c).unwrap();
        let mut names = Vec::new();
        for e in 0..30 {
            let plan = b.plan(&[0.0], true).unwrap();
            names.push(plan.phase.name());
            b.observe(&[0.0], &plan.trajectory, e as f64 * 0.01)
                .unwrap();
        }
        let expect: Vec<&str> = (0..30)
            .map(|e| match e {
                0..=4 => "random",
                5..=9 => "thompson",
                10..=14 => "mean+noise",
                _ => "mean",
            })
            .collect();
        assert_eq!(names, expect);
        assert!(b.done());
        assert_eq!(b.plan(&[0.0], true).unwrap().phase, Phase::Done);
    }

    /// With `noise_last_only` the waypoints before the last sample their posterior through
    /// the noise phase; the last one runs the schedule as written, as every waypoint does
    /// without it.
    #[test]
    fn noise_last_only_keeps_the_noise_phase_for_the_last_waypoint() {
        for last_only in [false, true] {
            let mut c = config(1, 2, 2, vec![20, 20], 0);
            c.random_episodes = 5;
            c.thompson_episodes = 10;
            c.noise_episodes = 15;
            c.min_samples = 3;
            c.plan.noise_last_only = last_only;
            let mut b = SequentialBandit::new(c).unwrap();
            let mut names = Vec::new();
            for e in 0..40 {
                let plan = b.plan(&[0.0], true).unwrap();
                names.push(plan.phase.name());
                b.observe(&[0.0], &plan.trajectory, e as f64 * 0.01)
                    .unwrap();
            }
            let expect: Vec<&str> = (0..40)
                .map(|e| match (e / 20, e % 20) {
                    (_, 0..=4) => "random",
                    (_, 5..=9) => "thompson",
                    (0, 10..=14) if last_only => "thompson",
                    (_, 10..=14) => "mean+noise",
                    _ => "mean",
                })
                .collect();
            assert_eq!(names, expect, "noise_last_only {last_only}");
        }
    }

    #[test]
    fn random_phase_lasts_until_the_ensemble_is_trained() {
        let mut c = config(1, 2, 1, vec![100], 0);
        c.random_episodes = 0;
        c.min_samples = 10;
        let mut b = SequentialBandit::new(c).unwrap();
        for e in 0..12 {
            let plan = b.plan(&[0.0], true).unwrap();
            assert_eq!(
                plan.phase == Phase::Random,
                e <= 10,
                "episode {e}: {:?}",
                plan.phase
            );
            b.observe(&[0.0], &plan.trajectory, 0.0).unwrap();
        }
    }

    #[test]
    fn exploration_noise_stays_inside_the_box() {
        let mut c = BanditConfig::new(
            vec![0.0],
            vec![1.0],
            vec![-0.5, -0.5, 0.0, -1.0],
            vec![0.5, 0.5, 0.3, 1.0],
            1,
        );
        c.ensemble.n_members = 2;
        c.ensemble.hidden = vec![16];
        c.random_episodes = 0;
        c.thompson_episodes = 0;
        c.noise_episodes = 1000;
        c.min_samples = 2;
        c.noise_prob = 1.0;
        c.noise_sigma = 5.0;
        c.gripper_index = Some(3);
        let mut b = SequentialBandit::new(c).unwrap();
        let mut flips = 0;
        for e in 0..40 {
            let plan = b.plan(&[0.5], true).unwrap();
            let w = &plan.trajectory;
            assert!(
                w[0].abs() <= 0.5
                    && w[1].abs() <= 0.5
                    && (0.0..=0.3).contains(&w[2])
                    && w[3].abs() <= 1.0,
                "{w:?}"
            );
            if e > 3 && plan.phase == Phase::MeanNoise && w[3] < 0.0 {
                flips += 1;
            }
            // Reward an open gripper so the mean prefers g > 0; flips make it negative.
            b.observe(&[0.5], w, w[3]).unwrap();
        }
        assert!(flips > 0);
    }

    #[test]
    fn bad_inputs_name_the_argument() {
        let mut b = SequentialBandit::new(config(2, 3, 2, vec![10, 10], 0)).unwrap();
        let err = |r: Result<()>| r.unwrap_err().to_string();
        assert!(b
            .plan(&[0.0], true)
            .unwrap_err()
            .to_string()
            .starts_with("context:"));
        assert!(b
            .plan(&[0.0, f64::INFINITY], true)
            .unwrap_err()
            .to_string()
            .starts_with("context:"));
        assert!(err(b.observe(&[0.0, 0.0], &[0.0, 0.0], 1.0)).starts_with("trajectory:"));
        assert!(err(b.observe(&[0.0, 0.0], &[0.0, f64::NAN, 0.0], 1.0)).starts_with("trajectory:"));
        assert!(err(b.observe(&[0.0, 0.0], &[0.0, 0.0, 0.0], f64::NAN)).starts_with("ret:"));
        assert_eq!(b.total_episodes(), 0);
    }

    #[test]
    fn last_phase_reports_every_plan_and_is_neither_saved_nor_compared() {
        let mut c = config(1, 2, 1, vec![30], 0);
        c.random_episodes = 2;
        c.min_samples = 1;
        let mut b = SequentialBandit::new(c).unwrap();
        assert_eq!(b.last_phase(), Phase::Random);
        run(&mut b, 5, 1);
        let before = b.clone();
        let p = b.plan(&[0.2], true).unwrap();
        assert!(matches!(p.phase, Phase::Thompson(_)));
        assert_eq!(b.last_phase(), p.phase);
        // Greedy and seeded plans report their phase too (the binding's last_phase).
        assert_eq!(b.plan(&[0.2], false).unwrap().phase, Phase::Mean);
        assert_eq!(b.last_phase(), Phase::Mean);
        let s = b.plan_seeded(&[0.2], true, 3).unwrap();
        assert!(matches!(s.phase, Phase::Thompson(_)));
        assert_eq!(b.last_phase(), s.phase);
        // A failed plan leaves it alone.
        assert!(b.plan(&[0.2, 0.3], false).is_err());
        assert_eq!(b.last_phase(), s.phase);
        // The exploring plan moved the learner's random stream, so `b` differs from
        // `before`; a greedy plan changes only last_phase, which equality leaves out.
        assert_ne!(b, before);
        let mut same = before.clone();
        same.plan(&[0.2], false).unwrap();
        assert_eq!(same, before);
        assert_ne!(same.last_phase(), before.last_phase());
        let loaded = SequentialBandit::from_bytes(&b.to_bytes().unwrap()).unwrap();
        assert_eq!(loaded, b);
        assert_eq!(loaded.last_phase(), Phase::Random);
    }

    /// A two-waypoint learner part-way through its first waypoint's Thompson phase.
    fn batch_learner(seed: u64) -> SequentialBandit {
        let mut c = config(1, 2, 2, vec![60, 60], seed);
        c.random_episodes = 10;
        c.thompson_episodes = 40;
        c.noise_episodes = 50;
        c.reset_prob = 0.3;
        c.reset_until = 30;
        let mut b = SequentialBandit::new(c).unwrap();
        let mut ctx_rng = Pcg64::seed_from_u64(seed + 100);
        for _ in 0..8 {
            let c = [ctx_rng.random_range(-1.0..1.0)];
            let p = b.plan(&c, true).unwrap();
            b.observe(&c, &p.trajectory, two_step_return(c[0], &p.trajectory))
                .unwrap();
        }
        b
    }

    #[test]
    fn a_batch_of_one_is_exactly_a_single_plan_and_observation() {
        let mut a = batch_learner(3);
        let mut b = a.clone();
        let mut ctx_rng = Pcg64::seed_from_u64(7);
        while !a.done() {
            let c = [ctx_rng.random_range(-1.0..1.0)];
            let pa = a.plan(&c, true).unwrap();
            let pb = b
                .plan_batch_interruptible(&c, 1, true, Interrupt::NEVER)
                .unwrap();
            assert_eq!(pb.len(), 1);
            assert_eq!(pa.trajectory, pb[0].trajectory);
            assert_eq!(pa.phase, pb[0].phase);
            let r = two_step_return(c[0], &pa.trajectory);
            a.observe(&c, &pa.trajectory, r).unwrap();
            b.observe_batch_interruptible(&c, &pb[0].trajectory, &[r], Interrupt::NEVER)
                .unwrap();
            assert!(
                a == b,
                "the learners diverged at episode {}",
                a.total_episodes()
            );
        }
    }

    /// Runs a learner in batches of `k` to its end; the batch sizes, contexts and returns
    /// depend only on the seed.
    fn run_batched(mut b: SequentialBandit, k: usize) -> (SequentialBandit, Vec<Phase>) {
        let mut ctx_rng = Pcg64::seed_from_u64(11);
        let mut phases = Vec::new();
        while !b.done() {
            let i = b.current_waypoint();
            let left = b.config().episodes_per_waypoint[i] - b.episode_in_waypoint();
            let n = k.min(left);
            let ctx: Vec<f64> = (0..n).map(|_| ctx_rng.random_range(-1.0..1.0)).collect();
            let plans = b
                .plan_batch_interruptible(&ctx, n, true, Interrupt::NEVER)
                .unwrap();
            assert_eq!(b.last_phase(), plans[n - 1].phase);
            let rows = plans[0].num_waypoints;
            let mut traj = Vec::new();
            let mut rets = Vec::new();
            for (j, p) in plans.iter().enumerate() {
                assert_eq!(p.num_waypoints, rows);
                assert_eq!(p.phase.name(), b.phase_after(j).name());
                phases.push(p.phase);
                rets.push(two_step_return(ctx[j], &p.trajectory));
                traj.extend_from_slice(&p.trajectory);
            }
            let (before_wp, before_ep) = (b.current_waypoint(), b.episode_in_waypoint());
            b.observe_batch_interruptible(&ctx, &traj, &rets, Interrupt::NEVER)
                .unwrap();
            if b.current_waypoint() == before_wp {
                assert_eq!(b.episode_in_waypoint(), before_ep + n);
            } else {
                assert_eq!(
                    b.episode_in_waypoint(),
                    0,
                    "a full batch freezes the waypoint"
                );
            }
        }
        (b, phases)
    }

    #[test]
    fn batches_follow_the_schedule_sample_members_and_do_not_depend_on_the_thread_count() {
        let start = batch_learner(5);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let (a, pa) = one.install(|| run_batched(start.clone(), 4));
        let (b, pb) = two.install(|| run_batched(start.clone(), 4));
        assert!(a == b, "the thread count changed the learner");
        assert_eq!(pa, pb);
        assert_eq!(a.total_episodes(), 120);
        // Each Thompson plan of a batch samples its own member: not all alike.
        let members: std::collections::BTreeSet<usize> = pa
            .iter()
            .filter_map(|p| match p {
                Phase::Thompson(m) => Some(*m),
                _ => None,
            })
            .collect();
        assert!(members.len() >= 3, "members sampled: {members:?}");
        // Every phase of the schedule was used, in the batches that crossed boundaries too.
        for name in ["random", "thompson", "mean+noise", "mean"] {
            assert!(pa.iter().any(|p| p.name() == name), "no {name} plan");
        }
        // The batched learner learns the synthetic task about as well as one episode at a
        // time on the same budget: the greedy plan's worst return over 8 probe contexts (the
        // best is 3), averaged over 4 seeds (batches of 4 lost 0.04 of it when written).
        let worst = |b: &SequentialBandit| {
            (0..8)
                .map(|k| {
                    let c = [-0.8 + 0.2 * k as f64];
                    two_step_return(c[0], &b.plan_greedy(&c).unwrap().trajectory)
                })
                .fold(f64::INFINITY, f64::min)
        };
        let mean_worst = |k: usize| {
            (0..4)
                .map(|seed| worst(&run_batched(batch_learner(seed), k).0))
                .sum::<f64>()
                / 4.0
        };
        let (w4, w1) = (mean_worst(4), mean_worst(1));
        assert!(
            w4 > 2.6 && w4 > w1 - 0.15,
            "batches of 4 {w4:.3}, of 1 {w1:.3}"
        );
    }

    #[test]
    fn a_batch_trains_as_many_adam_steps_as_its_single_observations() {
        let mut c = config(1, 2, 1, vec![50], 2);
        c.min_samples = 5;
        c.train_steps = 7;
        let mut b = SequentialBandit::new(c).unwrap();
        let ctx = [0.1, 0.2, 0.3, 0.4];
        let traj = [0.0; 8];
        // 4 samples: the dataset holds 1..=4, none above min_samples: no training.
        b.observe_batch_interruptible(&ctx, &traj, &[1.0, 2.0, 3.0, 4.0], Interrupt::NEVER)
            .unwrap();
        assert_eq!(b.ensembles[0].train_steps(), 0);
        // 4 more: 6, 7, 8 are above 5: three rounds of 7 steps.
        b.observe_batch_interruptible(&ctx, &traj, &[1.0, 2.0, 3.0, 4.0], Interrupt::NEVER)
            .unwrap();
        assert_eq!(b.ensembles[0].train_steps(), 21);
        assert_eq!(b.dataset_len(0).unwrap(), 8);
        assert_eq!(b.episode_in_waypoint(), 8);
    }

    #[test]
    fn a_batch_past_the_waypoints_end_or_of_bad_shape_is_refused_and_changes_nothing() {
        let mut b = batch_learner(9);
        let before = b.clone();
        let left = b.config().episodes_per_waypoint[0] - b.episode_in_waypoint();
        let ctx = vec![0.0; left + 1];
        let e = b
            .plan_batch_interruptible(&ctx, left + 1, true, Interrupt::NEVER)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("contexts") && e.contains(&format!("at most {left}")),
            "{e}"
        );
        // Greedy plans are not episodes of the schedule: any number.
        let greedy = b
            .plan_batch_interruptible(&ctx, left + 1, false, Interrupt::NEVER)
            .unwrap();
        assert_eq!(
            greedy[3].trajectory,
            b.plan_greedy(&[0.0]).unwrap().trajectory
        );
        let traj = vec![0.0; 2 * (left + 1)];
        let rets = vec![1.0; left + 1];
        let e = b
            .observe_batch_interruptible(&ctx, &traj, &rets, Interrupt::NEVER)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("returns") && e.contains(&format!("at most {left}")),
            "{e}"
        );
        let e = b
            .observe_batch_interruptible(&[0.0, 0.0], &[0.0; 6], &[1.0, 2.0], Interrupt::NEVER)
            .unwrap_err()
            .to_string();
        assert!(e.contains("trajectories"), "{e}");
        let e = b
            .observe_batch_interruptible(&[0.0, 0.0], &[0.0; 4], &[1.0, f64::NAN], Interrupt::NEVER)
            .unwrap_err()
            .to_string();
        assert!(e.contains("returns"), "{e}");
        let e = b
            .observe_batch_interruptible(&[0.0], &[0.0; 4], &[1.0, 2.0], Interrupt::NEVER)
            .unwrap_err()
            .to_string();
        assert!(e.contains("contexts"), "{e}");
        assert!(b == before, "a refused batch changed the learner");
    }
}
