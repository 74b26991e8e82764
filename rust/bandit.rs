//! The sequential bandit: Algorithm 1 of the paper ("Learning Waypoints via Posterior
//! Sampling"), one waypoint at a time.
//!
//! ```text
//! for i in 1..=T:                                  # waypoint i is the MAB B_i
//!     initialise N reward models θ_{i,1..N}, dataset D_i ← {}
//!     for each interaction of B_i:
//!         measure the start state s⁰ (the context)
//!         ξ ← {}
//!         for each frozen ensemble j < i:          # earlier waypoints, re-solved for s⁰
//!             s_R^j ← argmax_s mean_n R_θ{j,n}(s⁰, (ξ, s));  ξ ← (ξ, s_R^j)
//!         sample n ~ uniform(1, N)                 # Thompson sampling
//!         s_R^i ← argmax_s R_θ{i,n}(s⁰, (ξ, s));   ξ ← (ξ, s_R^i)
//!         roll out ξ, measure the return R;  D_i ← D_i ∪ {(s⁰, ξ, R)}
//!         train every θ_{i,n} on D_i (MSE)
//!     freeze θ_{i,1..N}
//! ```
//!
//! `plan` is lines 8–16 (it returns ξ; the caller rolls it out) and `observe` is lines
//! 17–21 plus the freeze. As the authors ran it, each waypoint's interactions follow a
//! schedule: uniform random waypoints first, then Thompson sampling, then the ensemble mean
//! (optionally with exploration noise, kept inside the box); early on a random member is
//! re-initialised now and then to keep the ensemble diverse. Every phase is configurable.
//!
//! All model inputs are normalised to [-1, 1] by their known bounds (the context box and
//! the waypoint box); the maximiser works in those normalised coordinates.

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::ensemble::{Ensemble, EnsembleConfig, Head, Scratch};
use crate::error::{check_finite, check_vector, invalid, Error, Result};
use crate::maximize::{maximize, MaximizeConfig};

/// Settings of the sequential bandit. [`BanditConfig::new`] fills in the authors' defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BanditConfig {
    /// Known bounds of the context (each `low <= high`; equal bounds mark a constant entry).
    pub context_low: Vec<f64>,
    pub context_high: Vec<f64>,
    /// The waypoint box (each `low < high`).
    pub waypoint_low: Vec<f64>,
    pub waypoint_high: Vec<f64>,
    /// T, the number of waypoints.
    pub num_waypoints: usize,
    /// Interactions spent on each waypoint (T entries).
    pub episodes_per_waypoint: Vec<usize>,
    /// Interactions (counted within a waypoint) below this use a uniform random waypoint.
    pub random_episodes: usize,
    /// Interactions below this (and at or above `random_episodes`) use Thompson sampling.
    pub thompson_episodes: usize,
    /// Interactions in `[thompson_episodes, noise_episodes)` use the ensemble mean plus
    /// exploration noise; later ones use the ensemble mean alone.
    pub noise_episodes: usize,
    /// The reward models.
    pub ensemble: EnsembleConfig,
    /// Adam steps per member after each interaction.
    pub train_steps: usize,
    /// Training starts once the dataset holds more than this many samples.
    pub min_samples: usize,
    /// Starts of the maximiser: the best waypoint seen so far plus `n_starts - 1`
    /// Gaussian perturbations of it.
    pub n_starts: usize,
    /// Extra uniformly random starts on top of `n_starts`.
    pub random_starts: usize,
    /// σ of the start perturbations, in normalised box units ([-1, 1] per coordinate).
    pub start_sigma: f64,
    /// The maximiser's own settings.
    pub maximize: MaximizeConfig,
    /// Probability that exploration noise is added to the position part of a waypoint.
    pub noise_prob: f64,
    /// σ of that noise, in normalised box units.
    pub noise_sigma: f64,
    /// Coordinate of the waypoint that commands the gripper (its sign opens or closes), if any.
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
    pub normalize_returns: bool,
    /// Seed of every random choice the learner makes.
    pub seed: u64,
}

impl BanditConfig {
    /// A configuration with the authors' settings (REFERENCE.md, Lift): N = 10 members of
    /// 2×128, 200 interactions per waypoint — 75 random, Thompson until 100, mean with
    /// noise until 175, mean afterwards — 100 Adam steps on minibatches of 30 after each,
    /// 5 starts.
    pub fn new(
        context_low: Vec<f64>,
        context_high: Vec<f64>,
        waypoint_low: Vec<f64>,
        waypoint_high: Vec<f64>,
        num_waypoints: usize,
    ) -> Self {
        Self {
            context_low,
            context_high,
            waypoint_low,
            waypoint_high,
            num_waypoints,
            episodes_per_waypoint: vec![200; num_waypoints],
            random_episodes: 75,
            thompson_episodes: 100,
            noise_episodes: 175,
            ensemble: EnsembleConfig::default(),
            train_steps: 100,
            min_samples: 30,
            n_starts: 5,
            random_starts: 0,
            start_sigma: 0.2,
            maximize: MaximizeConfig::default(),
            noise_prob: 0.5,
            noise_sigma: 0.1,
            gripper_index: None,
            gripper_flip_prob: 0.5,
            reset_prob: 0.05,
            reset_until: 100,
            return_scale: 1.0,
            normalize_returns: true,
            seed: 0,
        }
    }

    pub fn context_dim(&self) -> usize {
        self.context_low.len()
    }

    pub fn waypoint_dim(&self) -> usize {
        self.waypoint_low.len()
    }

    /// Checks every setting, naming the one at fault.
    pub fn validate(&self) -> Result<()> {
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
        Ok(())
    }
}

/// How a waypoint of a plan was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    /// Uniformly at random in the box.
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
}

impl Dataset {
    fn new(input_dim: usize) -> Self {
        Self {
            input_dim,
            x: Vec::new(),
            y: Vec::new(),
            best: None,
            norm: (0.0, 1.0),
        }
    }

    /// The targets standardised by this dataset's mean and standard deviation (recorded).
    fn standardized(&mut self) -> Vec<f32> {
        let n = self.y.len().max(1) as f64;
        let mean = self.y.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = self
            .y
            .iter()
            .map(|&v| (v as f64 - mean).powi(2))
            .sum::<f64>()
            / n;
        let std = var.sqrt();
        let std = if std > 1e-12 * mean.abs().max(1.0) {
            std
        } else {
            1.0
        };
        self.norm = (mean as f32, std as f32);
        self.y
            .iter()
            .map(|&v| ((v as f64 - mean) / std) as f32)
            .collect()
    }

    fn len(&self) -> usize {
        self.y.len()
    }

    fn push(&mut self, input: &[f32], target: f32) {
        self.x.extend_from_slice(input);
        self.y.push(target);
        let row = self.y.len() - 1;
        match self.best {
            Some(b) if self.y[b] >= target => {}
            _ => self.best = Some(row),
        }
    }

    /// The last `wp_dim` inputs of the best row (the waypoint this dataset is about).
    fn best_waypoint(&self, wp_dim: usize) -> Option<Vec<f64>> {
        self.best.map(|b| {
            let row = &self.x[b * self.input_dim..(b + 1) * self.input_dim];
            row[self.input_dim - wp_dim..]
                .iter()
                .map(|&v| v as f64)
                .collect()
        })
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

const MAGIC: &[u8; 8] = b"WPRLBNDT";
/// Version of the byte format written by [`SequentialBandit::to_bytes`].
pub const FORMAT_VERSION: u32 = 1;

/// The learner of Algorithm 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
}

/// Salt of the seed of greedy plans' start perturbations (see [`SequentialBandit::plan`]).
const GREEDY_SALT: u64 = 0x9E37_79B9_7F4A_7C15;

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
    /// A fresh learner at waypoint 0.
    pub fn new(config: BanditConfig) -> Result<Self> {
        config.validate()?;
        let mut rng = Pcg64::seed_from_u64(config.seed);
        let dim = config.context_dim() + config.waypoint_dim();
        let ensemble = Ensemble::new(config.ensemble.clone(), dim, &mut rng)?;
        Ok(Self {
            ensembles: vec![ensemble],
            datasets: vec![Dataset::new(dim)],
            config,
            waypoint: 0,
            episode: 0,
            total_episodes: 0,
            rng,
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
        if self.done() {
            return Phase::Done;
        }
        let e = self.episode;
        let trained = self.ensembles[self.waypoint].train_steps() > 0;
        let c = &self.config;
        if e < c.random_episodes || !trained {
            Phase::Random
        } else if e < c.thompson_episodes {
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
        let d = self.config.waypoint_dim();
        let sigma = self.config.start_sigma;
        let uniform = |rng: &mut Pcg64| -> Vec<f64> {
            (0..d).map(|_| rng.random_range(-1.0..=1.0)).collect()
        };
        let mut starts = Vec::with_capacity(self.config.n_starts + self.config.random_starts);
        match self.datasets[j].best_waypoint(d) {
            Some(best) => {
                let best: Vec<f64> = best.iter().map(|v| v.clamp(-1.0, 1.0)).collect();
                starts.push(best.clone());
                for _ in 1..self.config.n_starts {
                    starts.push(
                        best.iter()
                            .map(|&b| {
                                let z: f64 = StandardNormal.sample(rng);
                                (b + sigma * z).clamp(-1.0, 1.0)
                            })
                            .collect(),
                    );
                }
            }
            None => {
                for _ in 0..self.config.n_starts {
                    starts.push(uniform(rng));
                }
            }
        }
        for _ in 0..self.config.random_starts {
            starts.push(uniform(rng));
        }
        starts
    }

    /// argmax over the normalised box of `head` of ensemble `j`, given the normalised
    /// prefix `[context, waypoints 0..j]`.
    fn maximize_waypoint(
        &self,
        j: usize,
        head: Head,
        prefix: &[f32],
        rng: &mut Pcg64,
    ) -> Result<Vec<f64>> {
        let d = self.config.waypoint_dim();
        let ens = &self.ensembles[j];
        let p = prefix.len();
        let objective = |w: &[f64], g: &mut [f64]| -> f64 {
            thread_local! {
                static BUF: std::cell::RefCell<(Vec<f32>, Vec<f32>, Option<Scratch>)> =
                    const { std::cell::RefCell::new((Vec::new(), Vec::new(), None)) };
            }
            BUF.with(|b| {
                let (x, gx, sc) = &mut *b.borrow_mut();
                x.clear();
                x.extend_from_slice(prefix);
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
        let starts = self.starts(j, rng);
        let lo = vec![-1.0; d];
        let hi = vec![1.0; d];
        Ok(maximize(&objective, &starts, &lo, &hi, &self.config.maximize)?.x)
    }

    /// Lines 8–16 of Algorithm 1: the trajectory to roll out from `context`.
    ///
    /// With `explore`, the current waypoint follows the schedule (random, Thompson, mean
    /// with noise, mean); without it, every waypoint comes from its ensemble mean (the
    /// greedy plan, for evaluation: a pure function of the learner and the context — its
    /// maximiser starts are drawn from a fixed seed — so it never changes what the learner
    /// does next and the same context always gets the same plan). Returns
    /// `current_waypoint + 1` waypoints while learning and all `num_waypoints` once done.
    pub fn plan(&mut self, context: &[f64], explore: bool) -> Result<Plan> {
        if explore {
            let ctx = self.normalized_context(context)?;
            let mut rng = self.rng.clone();
            let plan = self.plan_with(&ctx, true, &mut rng)?;
            self.rng = rng;
            Ok(plan)
        } else {
            self.plan_greedy(context)
        }
    }

    /// A plan like [`SequentialBandit::plan`] whose random choices (member, noise, starts)
    /// come from `seed` instead of the learner's stream: it changes nothing in the learner.
    pub fn plan_seeded(&self, context: &[f64], explore: bool, seed: u64) -> Result<Plan> {
        let ctx = self.normalized_context(context)?;
        let mut rng = Pcg64::seed_from_u64(seed);
        self.plan_with(&ctx, explore, &mut rng)
    }

    /// Restarts the learner's random stream from `seed` (data and models are kept).
    pub fn reseed(&mut self, seed: u64) {
        self.config.seed = seed;
        self.rng = Pcg64::seed_from_u64(seed);
    }

    /// The greedy plan of [`SequentialBandit::plan`] (`explore = false`), from `&self`.
    pub fn plan_greedy(&self, context: &[f64]) -> Result<Plan> {
        let ctx = self.normalized_context(context)?;
        let mut rng = Pcg64::seed_from_u64(self.config.seed ^ GREEDY_SALT);
        self.plan_with(&ctx, false, &mut rng)
    }

    fn plan_with(&self, ctx: &[f32], explore: bool, rng: &mut Pcg64) -> Result<Plan> {
        let c = &self.config;
        let d = c.waypoint_dim();
        let mut prefix = ctx.to_vec();
        let mut traj_n: Vec<f64> = Vec::new();
        // Earlier waypoints: re-solved for this context on their frozen ensembles' means.
        let frozen = self.waypoint.min(c.num_waypoints);
        for j in 0..frozen {
            let w = self.maximize_waypoint(j, Head::Mean, &prefix, rng)?;
            prefix.extend(w.iter().map(|&v| v as f32));
            traj_n.extend(w);
        }
        let mut phase = Phase::Done;
        if !self.done() {
            let i = self.waypoint;
            phase = if explore {
                self.next_phase()
            } else {
                Phase::Mean
            };
            let trained = self.ensembles[i].train_steps() > 0;
            let w = match phase {
                Phase::Random => (0..d).map(|_| rng.random_range(-1.0..=1.0)).collect(),
                Phase::Thompson(_) => {
                    let k = rng.random_range(0..self.ensembles[i].n_members());
                    phase = Phase::Thompson(k);
                    self.maximize_waypoint(i, Head::Member(k), &prefix, rng)?
                }
                Phase::MeanNoise => {
                    let mut w = self.maximize_waypoint(i, Head::Mean, &prefix, rng)?;
                    self.add_noise(&mut w, rng);
                    w
                }
                Phase::Mean | Phase::Done if trained => {
                    self.maximize_waypoint(i, Head::Mean, &prefix, rng)?
                }
                // Greedy plan before any training: the best waypoint seen so far, else the
                // centre of the box.
                _ => self.datasets[i]
                    .best_waypoint(d)
                    .unwrap_or_else(|| vec![0.0; d]),
            };
            traj_n.extend(w);
        }
        let k = traj_n.len() / d;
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
                // Flip the command's sign in workspace units, expressed in the normalised box.
                let (lo, hi) = (c.waypoint_low[g], c.waypoint_high[g]);
                let real = denormalize(w[g], lo, hi);
                w[g] = normalize(-real, lo, hi);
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

    /// Lines 17–21 of Algorithm 1: record `(context, trajectory, return)` for the current
    /// waypoint, train its ensemble, advance the schedule, and freeze the ensemble when the
    /// waypoint's interactions are used up. `trajectory` holds at least
    /// `current_waypoint + 1` waypoints (`k × waypoint_dim`, row-major, as executed);
    /// later ones are ignored. Once every waypoint is learned, it only counts the episode.
    pub fn observe(&mut self, context: &[f64], trajectory: &[f64], ret: f64) -> Result<()> {
        let ctx = self.normalized_context(context)?;
        if !ret.is_finite() {
            return Err(invalid(
                "ret",
                format!("expected a finite return, got {ret}"),
            ));
        }
        if self.done() {
            self.check_trajectory(trajectory, 1)?;
            self.total_episodes += 1;
            return Ok(());
        }
        let i = self.waypoint;
        self.check_trajectory(trajectory, i + 1)?;
        let x = self.model_input(&ctx, trajectory, i + 1);
        let target = (ret * self.config.return_scale) as f32;
        if !target.is_finite() {
            return Err(invalid(
                "ret",
                format!("return {ret} × return_scale overflows float32"),
            ));
        }
        self.datasets[i].push(&x, target);
        // Diversity: early on, now and then re-initialise one random member.
        if self.episode < self.config.reset_until
            && self.config.reset_prob > 0.0
            && self.rng.random_bool(self.config.reset_prob)
        {
            let k = self.rng.random_range(0..self.ensembles[i].n_members());
            self.ensembles[i].reset_member(k, &mut self.rng)?;
        }
        self.train_current()?;
        self.episode += 1;
        self.total_episodes += 1;
        if self.episode >= self.config.episodes_per_waypoint[i] {
            self.freeze()?;
        }
        Ok(())
    }

    fn train_current(&mut self) -> Result<()> {
        let i = self.waypoint;
        if self.datasets[i].len() <= self.config.min_samples {
            return Ok(());
        }
        let y = if self.config.normalize_returns {
            self.datasets[i].standardized()
        } else {
            self.datasets[i].y.clone()
        };
        let ds = &self.datasets[i];
        self.ensembles[i].train(&ds.x, &y, self.config.train_steps, &mut self.rng)?;
        Ok(())
    }

    /// Line 22: save the current ensemble and move on to the next waypoint.
    fn freeze(&mut self) -> Result<()> {
        self.waypoint += 1;
        self.episode = 0;
        if !self.done() {
            let dim = self.config.context_dim() + (self.waypoint + 1) * self.config.waypoint_dim();
            let e = Ensemble::new(self.config.ensemble.clone(), dim, &mut self.rng)?;
            self.ensembles.push(e);
            self.datasets.push(Dataset::new(dim));
        }
        Ok(())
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
        if self.done() {
            return Err(invalid(
                "trajectories",
                "every waypoint is already learned and frozen",
            ));
        }
        let n = returns.len();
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
        for r in 0..n {
            let ctx = self.normalized_context(&contexts[r * c..(r + 1) * c])?;
            let x = self.model_input(&ctx, &trajectories[r * k * d..(r + 1) * k * d], i + 1);
            self.datasets[i].push(&x, (returns[r] * self.config.return_scale) as f32);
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

    /// The whole learner as bytes: magic, format version, length, CRC-32, then the state.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let payload = bincode::serialize(self)
            .map_err(|e| Error::Decode(format!("cannot encode state: {e}")))?;
        let mut out = Vec::with_capacity(payload.len() + 24);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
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
        if version != FORMAT_VERSION {
            return Err(Error::Decode(format!(
                "format version {version} is not supported (this build reads version {FORMAT_VERSION})"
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
        let state: SequentialBandit = bincode::deserialize(payload)
            .map_err(|e| Error::Decode(format!("malformed state: {e}")))?;
        state
            .config
            .validate()
            .map_err(|e| Error::Decode(format!("invalid stored configuration: {e}")))?;
        state.check_consistency()?;
        Ok(state)
    }

    fn check_consistency(&self) -> Result<()> {
        let c = &self.config;
        let started = self.waypoint.min(c.num_waypoints - 1) + 1;
        let ok = self.ensembles.len() == started
            && self.datasets.len() == started
            && self.ensembles.iter().enumerate().all(|(j, e)| {
                let dim = c.context_dim() + (j + 1) * c.waypoint_dim();
                e.input_dim() == dim && e.is_consistent() && self.datasets[j].input_dim == dim
            })
            && self
                .datasets
                .iter()
                .all(|ds| ds.x.len() == ds.y.len() * ds.input_dim);
        if ok {
            Ok(())
        } else {
            Err(Error::Decode(
                "inconsistent state: ensembles and datasets do not match the configuration".into(),
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small, fast learner for synthetic problems (the authors' 10 × 2×128 is exercised
    /// by the Python tests and the speed benchmark).
    fn config(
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
        c
    }

    fn sq(a: &[f64], b: &[f64]) -> f64 {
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

    fn targets(c: f64) -> ([f64; 2], [f64; 2]) {
        ([0.5 * c, 0.3], [-0.4, 0.5 * c])
    }

    /// Waypoint 2 pays only once waypoint 1 is within 0.25 of its target.
    fn two_step_return(c: f64, traj: &[f64]) -> f64 {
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
        for k in 0..8 {
            let c = [-0.8 + 0.2 * k as f64];
            let plan = b.plan(&c, false).unwrap();
            assert_eq!(plan.num_waypoints, 2);
            let (a, t) = targets(c[0]);
            let e1 = sq(&plan.trajectory[..2], &a).sqrt();
            let e2 = sq(&plan.trajectory[2..], &t).sqrt();
            assert!(
                e1 < 0.15 && e2 < 0.2,
                "context {c:?}: {:?} vs {a:?} {t:?} (errors {e1:.3}, {e2:.3})",
                plan.trajectory
            );
        }
    }

    fn run(b: &mut SequentialBandit, episodes: usize, ctx_seed: u64) -> Vec<Vec<f64>> {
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
    fn frozen_waypoints_do_not_change_after_switch() {
        let mut b = SequentialBandit::new(config(1, 2, 2, vec![50, 100], 9)).unwrap();
        run(&mut b, 50, 3);
        assert_eq!(b.current_waypoint(), 1);
        let frozen = b.ensembles[0].clone();
        let before = b.plan(&[0.4], false).unwrap().trajectory[..2].to_vec();
        run(&mut b, 40, 4);
        assert_eq!(b.ensembles[0], frozen);
        let after = b.plan(&[0.4], false).unwrap().trajectory[..2].to_vec();
        assert_eq!(before, after);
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
        newer[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
        assert!(msg(SequentialBandit::from_bytes(&newer)).contains("version"));
    }

    #[test]
    fn bad_settings_and_inputs_name_the_argument() {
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
        let mut c = base.clone();
        c.gripper_index = Some(3);
        assert!(name(c).starts_with("gripper_index:"));
        let mut c = base.clone();
        c.context_low[0] = f64::NAN;
        assert!(name(c).starts_with("context_low:"));

        let mut b = SequentialBandit::new(base).unwrap();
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
}
