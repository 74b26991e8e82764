//! Ceilings on every size the engine allocates by, checked once — by the constructors and
//! by `from_bytes`, through the same validation — before anything is allocated, so that an
//! absurd setting or a hostile saved state is refused with
//! [`Error::InvalidArgument`](crate::error::Error) (`ValueError` in Python) naming the
//! setting and the limit, never an abort, an overflow or a hang.
//!
//! Each ceiling sits far above any real use (the paper's set-up: 10 members of 2×128, 2 to
//! 4 waypoints of 3 to 7 coordinates, contexts of tens of entries, 5 starts, 100 Adam steps,
//! 200 interactions per waypoint) and below what would exhaust a machine by itself; what
//! several large settings need together is bounded by the memory estimate
//! ([`bandit_bytes`], [`ensemble_bytes`]) against [`MAX_MEMORY_BYTES`]. README
//! "Reliability" has the table.

use crate::error::{invalid, Result};

/// Members per ensemble: the paper uses 10; deep-ensemble work rarely exceeds 100.
pub const MAX_MEMBERS: usize = 1024;
/// Width of a hidden layer: the paper uses 128; 4096 is the width of large MLPs.
pub const MAX_WIDTH: usize = 4096;
/// Hidden layers per member: the paper uses 2; a reward model deeper than 16 layers of
/// LeakyReLU does not train without residual connections anyway.
pub const MAX_DEPTH: usize = 16;
/// Waypoints T: manipulation tasks use 2 to 6.
pub const MAX_WAYPOINTS: usize = 64;
/// Entries of the context (the start state): proprioception and object poses are tens;
/// 4096 is well above any state vector (images are not contexts).
pub const MAX_CONTEXT_DIM: usize = 4096;
/// Coordinates of a waypoint: 3 to 7 in practice (position, orientation, gripper).
pub const MAX_WAYPOINT_DIM: usize = 4096;
/// Input features of a bare `Ensemble` (a bandit's inputs are bounded by the context and
/// waypoint limits): 2^20, a million features.
pub const MAX_INPUT_DIM: usize = 1 << 20;
/// Maximiser starts, `n_starts` and `random_starts` each: the paper uses 5.
pub const MAX_STARTS: usize = 1024;
/// Adam steps per training round (`train_steps`, `Ensemble.train`'s `steps`): the paper
/// uses 100; a million steps is hours of training per interaction.
pub const MAX_TRAIN_STEPS: usize = 1_000_000;
/// The maximiser's iterations per start: the default is 100; L-BFGS converges in tens.
pub const MAX_ITER: usize = 100_000;
/// L-BFGS correction pairs: the default is 6; more than 1024 is never useful.
pub const MAX_LBFGS_MEMORY: usize = 1024;
/// Minibatch size: the paper uses 30.
pub const MAX_BATCH: usize = 1 << 16;
/// Interactions per waypoint (`episodes_per_waypoint`): the paper uses 200 — each one is a
/// rollout on a robot or a simulator.
pub const MAX_EPISODES: usize = 1_000_000;
/// Samples in one waypoint's dataset (observed interactions plus `add_samples`).
pub const MAX_DATASET_ROWS: usize = 10_000_000;
/// Magnitude of a bare `Ensemble`'s training inputs and targets (`x`, `y`): float32
/// holds values up to 3.4e38, but the squared error of a target near that bound overflows
/// and the loss becomes NaN; at 1e15 a minibatch's squared errors stay finite. A bandit's
/// inputs are normalised to [-1, 1] and its targets standardised, far inside this.
pub const MAX_ABS_VALUE: f32 = 1e15;
/// The memory a configuration may need by the estimate below: 4 GiB, about 270 times
/// the paper's learner (≈ 15 MiB by the same estimate: two waypoints of 10 × 2×128) and
/// under the memory of any machine that trains one.
pub const MAX_MEMORY_BYTES: u64 = 4 << 30;

/// Refuses `value > max` for the setting `name`.
pub fn at_most(name: &str, value: usize, max: usize) -> Result<()> {
    if value > max {
        return Err(invalid(
            name,
            format!("expected at most {max} (the engine's limit), got {value}"),
        ));
    }
    Ok(())
}

/// Parameters of one network with inputs `input_dim`, hidden layers `hidden` and a scalar
/// output (weights and biases), or None when the count overflows.
pub fn n_params(input_dim: usize, hidden: &[usize]) -> Option<usize> {
    let mut n: usize = 0;
    let mut fan_in = input_dim;
    for &fan_out in hidden.iter().chain(std::iter::once(&1)) {
        let layer = fan_in.checked_mul(fan_out)?.checked_add(fan_out)?;
        n = n.checked_add(layer)?;
        fan_in = fan_out;
    }
    Some(n)
}

/// Bytes an ensemble of `n_members` networks (`input_dim`, `hidden`) needs, by estimate:
/// per member the parameters, the two Adam moments and the prior network (4 × f32 each),
/// and while training a second copy of them (the call works on a copy it commits at the
/// end) and a workspace of a gradient and the minibatch's activations (`batch` rows).
/// Saturates instead of overflowing.
pub fn ensemble_bytes(n_members: usize, input_dim: usize, hidden: &[usize], batch: usize) -> u64 {
    let params = n_params(input_dim, hidden).map_or(u64::MAX, |n| n as u64);
    let widest = hidden.iter().copied().max().unwrap_or(1).max(input_dim) as u64;
    let acts = hidden.iter().map(|&h| h as u64).sum::<u64>() + 1;
    let batch = batch as u64;
    // (params, adam_m, adam_v, prior) × 2 for the copy, + gradient.
    let per_member = params
        .saturating_mul(9)
        .saturating_add(batch.saturating_mul(input_dim as u64 + 1))
        .saturating_add(batch.saturating_mul(acts).saturating_mul(2))
        .saturating_add(batch.saturating_mul(widest).saturating_mul(2))
        .saturating_mul(4);
    per_member.saturating_mul(n_members as u64)
}

/// Refuses an estimate above [`MAX_MEMORY_BYTES`], naming `name`.
pub fn check_memory(name: &str, bytes: u64) -> Result<()> {
    if bytes > MAX_MEMORY_BYTES {
        return Err(invalid(
            name,
            format!(
                "this configuration needs about {:.1} GiB by the engine's estimate, above its limit of {} GiB",
                bytes as f64 / (1u64 << 30) as f64,
                MAX_MEMORY_BYTES >> 30
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameter_counts_are_checked() {
        assert_eq!(
            n_params(14, &[128, 128]),
            Some(14 * 128 + 128 + 128 * 128 + 128 + 129)
        );
        assert_eq!(n_params(14, &[1 << 60]), None);
        assert_eq!(n_params(2, &[1 << 62]), None);
        assert_eq!(ensemble_bytes(2, 14, &[1 << 62], 30), u64::MAX);
        let paper = ensemble_bytes(10, 14, &[128, 128], 30);
        assert!(paper < 10 << 20, "{paper}");
        assert!(check_memory("hidden", ensemble_bytes(4, 14, &[1_000_000; 3], 30)).is_err());
        assert!(at_most("n_starts", 10_000_000_000, MAX_STARTS)
            .unwrap_err()
            .to_string()
            .starts_with("n_starts: expected at most 1024"));
    }
}
