//! The waypoint maximiser: `argmax_{s ∈ box} f(s)` from several starts.
//!
//! The authors call scipy's SLSQP on a float32 network with finite-difference gradients,
//! whose steps sit near rounding noise. Here the gradient is analytic (backpropagated to the
//! input, see `ensemble.rs`) and the method is a projected quasi-Newton one in the spirit of
//! L-BFGS-B: an L-BFGS direction on the variables not held at a bound, a projected
//! backtracking (Armijo) line search along the projection arc, and a fall-back to the
//! projected steepest descent when curvature information misleads. Each start is optimised
//! independently and the best final point over all starts is returned.
//!
//! Everything is stated for minimisation of `g(s) = -f(s)` internally; the public entry
//! points maximise.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};
use crate::interrupt::Interrupt;
use crate::limits::{self, at_most};

/// Settings of the maximiser.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaximizeConfig {
    /// Iteration limit per start.
    pub max_iter: usize,
    /// Stop when the projected gradient's largest entry falls below this.
    pub gtol: f64,
    /// Stop when an iteration improves the objective by less than `ftol · max(1, |f|)`.
    /// The default, 1e-6, is scipy SLSQP's and sits at the resolution of a float32 network:
    /// smaller improvements are rounding noise.
    pub ftol: f64,
    /// Number of correction pairs kept by L-BFGS.
    pub memory: usize,
}

impl Default for MaximizeConfig {
    fn default() -> Self {
        Self {
            max_iter: 100,
            gtol: 1e-5,
            ftol: 1e-6,
            memory: 6,
        }
    }
}

impl MaximizeConfig {
    pub fn validate(&self) -> Result<()> {
        if self.max_iter == 0 {
            return Err(invalid("max_iter", "expected at least 1 iteration"));
        }
        at_most("max_iter", self.max_iter, limits::MAX_ITER)?;
        at_most("memory", self.memory, limits::MAX_LBFGS_MEMORY)?;
        if !(self.gtol.is_finite() && self.gtol >= 0.0) {
            return Err(invalid(
                "gtol",
                format!("expected a tolerance >= 0, got {}", self.gtol),
            ));
        }
        if !(self.ftol.is_finite() && self.ftol >= 0.0) {
            return Err(invalid(
                "ftol",
                format!("expected a tolerance >= 0, got {}", self.ftol),
            ));
        }
        if self.memory == 0 {
            return Err(invalid("memory", "expected at least 1 correction pair"));
        }
        Ok(())
    }
}

/// The outcome of one maximisation.
#[derive(Debug, Clone, PartialEq)]
pub struct Maximum {
    /// The best point found, inside the box.
    pub x: Vec<f64>,
    /// The objective there.
    pub value: f64,
    /// Which start it came from.
    pub start: usize,
    /// Objective evaluations over all starts.
    pub evaluations: usize,
}

fn project(x: &mut [f64], lo: &[f64], hi: &[f64]) {
    for ((v, &l), &h) in x.iter_mut().zip(lo).zip(hi) {
        *v = v.clamp(l, h);
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Minimises `g` (value and gradient) over the box from one start. Returns the final
/// point, value and number of evaluations.
fn minimize_one<G>(
    g: &G,
    start: &[f64],
    lo: &[f64],
    hi: &[f64],
    cfg: &MaximizeConfig,
    interrupt: Interrupt<'_>,
) -> (Vec<f64>, f64, usize)
where
    G: Fn(&[f64], &mut [f64]) -> f64,
{
    let n = start.len();
    let mut x = start.to_vec();
    project(&mut x, lo, hi);
    let mut grad = vec![0.0; n];
    let mut f = g(&x, &mut grad);
    let mut evals = 1;
    let mut s_hist: Vec<Vec<f64>> = Vec::new();
    let mut y_hist: Vec<Vec<f64>> = Vec::new();
    let mut x_new = vec![0.0; n];
    let mut g_new = vec![0.0; n];
    let mut dir = vec![0.0; n];
    let mut free = vec![true; n];
    if !f.is_finite() {
        return (x, f, evals);
    }
    for _ in 0..cfg.max_iter {
        if interrupt.raised() {
            break;
        }
        // Projected gradient and the free set (variables not held at a bound by the gradient).
        let mut pg_max: f64 = 0.0;
        for i in 0..n {
            let held = (x[i] <= lo[i] && grad[i] > 0.0) || (x[i] >= hi[i] && grad[i] < 0.0);
            free[i] = !held;
            let p = (x[i] - grad[i]).clamp(lo[i], hi[i]) - x[i];
            pg_max = pg_max.max(p.abs());
        }
        if pg_max <= cfg.gtol {
            break;
        }
        // L-BFGS two-loop recursion on the free variables.
        for i in 0..n {
            dir[i] = if free[i] { -grad[i] } else { 0.0 };
        }
        let k = s_hist.len();
        let mut alpha = vec![0.0; k];
        let masked_dot = |a: &[f64], b: &[f64]| -> f64 {
            (0..n).filter(|&i| free[i]).map(|i| a[i] * b[i]).sum()
        };
        let mut usable = true;
        for j in (0..k).rev() {
            let sy = masked_dot(&s_hist[j], &y_hist[j]);
            if sy <= 1e-12 {
                usable = false;
                break;
            }
            alpha[j] = masked_dot(&s_hist[j], &dir) / sy;
            for i in 0..n {
                if free[i] {
                    dir[i] -= alpha[j] * y_hist[j][i];
                }
            }
        }
        if usable && k > 0 {
            let (s, y) = (&s_hist[k - 1], &y_hist[k - 1]);
            let gamma = masked_dot(s, y) / masked_dot(y, y).max(1e-300);
            for d in dir.iter_mut() {
                *d *= gamma;
            }
            for j in 0..k {
                let rho = 1.0 / masked_dot(&s_hist[j], &y_hist[j]);
                let beta = rho * masked_dot(&y_hist[j], &dir);
                for i in 0..n {
                    if free[i] {
                        dir[i] += (alpha[j] - beta) * s_hist[j][i];
                    }
                }
            }
        }
        let slope = dot(&grad, &dir);
        if !usable || !slope.is_finite() || slope >= 0.0 {
            // Curvature pairs are unusable here: restart from steepest descent.
            s_hist.clear();
            y_hist.clear();
            for i in 0..n {
                dir[i] = if free[i] { -grad[i] } else { 0.0 };
            }
        }
        // First step of a steepest-descent direction: at most the box's scale.
        let mut step = if s_hist.is_empty() {
            let dmax = dir.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let span = lo.iter().zip(hi).fold(0.0f64, |m, (l, h)| m.max(h - l));
            (0.25 * span / dmax.max(1e-300))
                .min(1.0 / dmax.max(1e-300))
                .max(1e-12)
        } else {
            1.0
        };
        // Projected backtracking line search (Armijo on the actual projected step).
        let mut accepted = false;
        let mut f_new = f;
        for _ in 0..40 {
            for i in 0..n {
                x_new[i] = (x[i] + step * dir[i]).clamp(lo[i], hi[i]);
            }
            let decrease: f64 = (0..n).map(|i| grad[i] * (x_new[i] - x[i])).sum();
            f_new = g(&x_new, &mut g_new);
            evals += 1;
            if f_new.is_finite() && f_new <= f + 1e-4 * decrease && decrease < 0.0 {
                accepted = true;
                break;
            }
            step *= 0.5;
        }
        if !accepted {
            if s_hist.is_empty() {
                break;
            }
            s_hist.clear();
            y_hist.clear();
            continue;
        }
        let s: Vec<f64> = (0..n).map(|i| x_new[i] - x[i]).collect();
        let y: Vec<f64> = (0..n).map(|i| g_new[i] - grad[i]).collect();
        if dot(&s, &y) > 1e-12 {
            if s_hist.len() == cfg.memory {
                s_hist.remove(0);
                y_hist.remove(0);
            }
            s_hist.push(s);
            y_hist.push(y);
        }
        let improvement = f - f_new;
        x.copy_from_slice(&x_new);
        grad.copy_from_slice(&g_new);
        f = f_new;
        if improvement <= cfg.ftol * f.abs().max(1.0) {
            break;
        }
    }
    (x, f, evals)
}

fn check_box(lo: &[f64], hi: &[f64]) -> Result<()> {
    if lo.len() != hi.len() || lo.is_empty() {
        return Err(invalid(
            "bounds",
            format!(
                "expected low and high of one positive length, got {} and {}",
                lo.len(),
                hi.len()
            ),
        ));
    }
    for i in 0..lo.len() {
        if !(lo[i].is_finite() && hi[i].is_finite() && lo[i] <= hi[i]) {
            return Err(invalid(
                "bounds",
                format!(
                    "expected finite low <= high, got [{}, {}] at index {i}",
                    lo[i], hi[i]
                ),
            ));
        }
    }
    Ok(())
}

/// Maximises `f` (returning the value and writing the gradient) over the box `[lo, hi]`
/// from each of `starts` (projected into the box first), in parallel. The best final point
/// wins; ties go to the earliest start, so the result does not depend on thread timing.
pub fn maximize<F>(
    f: &F,
    starts: &[Vec<f64>],
    lo: &[f64],
    hi: &[f64],
    cfg: &MaximizeConfig,
) -> Result<Maximum>
where
    F: Fn(&[f64], &mut [f64]) -> f64 + Sync,
{
    maximize_interruptible(f, starts, lo, hi, cfg, Interrupt::NEVER)
}

/// [`maximize`], checking `interrupt` before every iteration of every start: once it is
/// raised, the call returns [`crate::error::Error::Interrupted`].
pub fn maximize_interruptible<F>(
    f: &F,
    starts: &[Vec<f64>],
    lo: &[f64],
    hi: &[f64],
    cfg: &MaximizeConfig,
    interrupt: Interrupt<'_>,
) -> Result<Maximum>
where
    F: Fn(&[f64], &mut [f64]) -> f64 + Sync,
{
    check_box(lo, hi)?;
    cfg.validate()?;
    if starts.is_empty() {
        return Err(invalid("starts", "expected at least one start"));
    }
    for (k, s) in starts.iter().enumerate() {
        if s.len() != lo.len() || s.iter().any(|v| !v.is_finite()) {
            return Err(invalid(
                "starts",
                format!(
                    "start {k}: expected {} finite values, got {:?}",
                    lo.len(),
                    s
                ),
            ));
        }
    }
    let neg = |x: &[f64], g: &mut [f64]| -> f64 {
        let v = f(x, g);
        for gi in g.iter_mut() {
            *gi = -*gi;
        }
        -v
    };
    let results: Vec<(Vec<f64>, f64, usize)> = starts
        .par_iter()
        .map(|s| minimize_one(&neg, s, lo, hi, cfg, interrupt))
        .collect();
    interrupt.check()?;
    let evaluations = results.iter().map(|r| r.2).sum();
    let mut best = 0;
    for (k, r) in results.iter().enumerate() {
        let b = &results[best];
        if r.1 < b.1 || (b.1.is_nan() && !r.1.is_nan()) {
            best = k;
        }
    }
    let (x, v, _) = results[best].clone();
    Ok(Maximum {
        x,
        value: -v,
        start: best,
        evaluations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    fn uniform_starts(n: usize, dim: usize, lo: f64, hi: f64, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = Pcg64::seed_from_u64(seed);
        (0..n)
            .map(|_| (0..dim).map(|_| rng.random_range(lo..hi)).collect())
            .collect()
    }

    #[test]
    fn finds_interior_maximum_of_a_concave_quadratic_to_tight_tolerances() {
        let c = [0.3, -0.4, 0.1];
        let f = |x: &[f64], g: &mut [f64]| {
            let mut v = 0.0;
            for i in 0..3 {
                let w = (i + 1) as f64;
                v -= w * (x[i] - c[i]).powi(2);
                g[i] = -2.0 * w * (x[i] - c[i]);
            }
            v
        };
        let m = maximize(
            &f,
            &[vec![0.9, 0.9, -0.9]],
            &[-1.0; 3],
            &[1.0; 3],
            &MaximizeConfig {
                ftol: 1e-14,
                ..Default::default()
            },
        )
        .unwrap();
        for i in 0..3 {
            assert!((m.x[i] - c[i]).abs() < 1e-5, "{:?}", m.x);
        }
    }

    #[test]
    fn default_tolerances_land_within_a_millimetre_of_the_optimum() {
        // 1e-3 in normalised units is 0.5 mm on a ±0.5 m box.
        let c = [0.3, -0.4, 0.1];
        let f = |x: &[f64], g: &mut [f64]| {
            let mut v = 0.0;
            for i in 0..3 {
                v -= (x[i] - c[i]).powi(2);
                g[i] = -2.0 * (x[i] - c[i]);
            }
            v
        };
        let m = maximize(
            &f,
            &[vec![-0.9, 0.9, 0.9]],
            &[-1.0; 3],
            &[1.0; 3],
            &MaximizeConfig::default(),
        )
        .unwrap();
        for i in 0..3 {
            assert!((m.x[i] - c[i]).abs() < 1e-3, "{:?}", m.x);
        }
    }

    #[test]
    fn stops_on_the_box_when_the_maximum_lies_outside() {
        // max of x0 + 2 x1 - x2² on [-1,1]³ is at (1, 1, 0).
        let f = |x: &[f64], g: &mut [f64]| {
            g[0] = 1.0;
            g[1] = 2.0;
            g[2] = -2.0 * x[2];
            x[0] + 2.0 * x[1] - x[2] * x[2]
        };
        let m = maximize(
            &f,
            &[vec![0.0, -0.5, 0.7]],
            &[-1.0; 3],
            &[1.0; 3],
            &MaximizeConfig::default(),
        )
        .unwrap();
        assert!(
            (m.x[0] - 1.0).abs() < 1e-9 && (m.x[1] - 1.0).abs() < 1e-9 && m.x[2].abs() < 1e-5,
            "{:?}",
            m.x
        );
    }

    /// Negated Rastrigin on [-5.12, 5.12]²: global maximum 0 at the origin, ~100 local maxima.
    #[test]
    fn finds_the_global_maximum_of_rastrigin_from_its_starts() {
        let f = |x: &[f64], g: &mut [f64]| {
            let tau = std::f64::consts::TAU;
            let mut v = -20.0;
            for i in 0..2 {
                v -= x[i] * x[i] - 10.0 * (tau * x[i]).cos();
                g[i] = -(2.0 * x[i] + 10.0 * tau * (tau * x[i]).sin());
            }
            v
        };
        let starts = uniform_starts(200, 2, -5.12, 5.12, 7);
        let m = maximize(
            &f,
            &starts,
            &[-5.12; 2],
            &[5.12; 2],
            &MaximizeConfig::default(),
        )
        .unwrap();
        assert!(m.value > -1e-8, "value {} at {:?}", m.value, m.x);
        assert!(m.x.iter().all(|v| v.abs() < 1e-4), "{:?}", m.x);
    }

    /// A mixture of Gaussian bumps with the tallest one in a corner region.
    #[test]
    fn finds_the_tallest_of_several_bumps() {
        let bumps = [
            ([-0.6, 0.5, 0.0], 1.0, 0.2),
            ([0.5, -0.5, 0.4], 1.6, 0.15),
            ([0.1, 0.1, -0.7], 1.3, 0.25),
        ];
        let f = |x: &[f64], g: &mut [f64]| {
            g.fill(0.0);
            let mut v = 0.0;
            for (c, h, w) in &bumps {
                let d2: f64 = (0..3).map(|i| (x[i] - c[i]).powi(2)).sum();
                let e = h * (-d2 / (2.0 * w * w)).exp();
                v += e;
                for i in 0..3 {
                    g[i] += -e * (x[i] - c[i]) / (w * w);
                }
            }
            v
        };
        let starts = uniform_starts(20, 3, -1.0, 1.0, 3);
        let m = maximize(
            &f,
            &starts,
            &[-1.0; 3],
            &[1.0; 3],
            &MaximizeConfig::default(),
        )
        .unwrap();
        for i in 0..3 {
            assert!((m.x[i] - bumps[1].0[i]).abs() < 1e-3, "{:?}", m.x);
        }
        assert!((m.value - 1.6).abs() < 1e-3);
    }

    #[test]
    fn projects_starts_outside_the_box() {
        let f = |x: &[f64], g: &mut [f64]| {
            g[0] = -2.0 * x[0];
            -x[0] * x[0]
        };
        let m = maximize(
            &f,
            &[vec![7.0]],
            &[-1.0],
            &[1.0],
            &MaximizeConfig::default(),
        )
        .unwrap();
        assert!(m.x[0].abs() < 1e-6);
    }

    #[test]
    fn rejects_bad_boxes_and_starts() {
        let f = |_: &[f64], g: &mut [f64]| {
            g.fill(0.0);
            0.0
        };
        let cfg = MaximizeConfig::default();
        assert!(maximize(&f, &[vec![0.0]], &[1.0], &[-1.0], &cfg).is_err());
        assert!(maximize(&f, &[], &[-1.0], &[1.0], &cfg).is_err());
        let e = maximize(&f, &[vec![f64::NAN]], &[-1.0], &[1.0], &cfg).unwrap_err();
        assert!(e.to_string().starts_with("starts:"));
    }
}
