//! The reward-model ensemble: N small MLPs `R_θn(s⁰, ξ)` trained together.
//!
//! Each member is an MLP with LeakyReLU hidden layers and a scalar output, Xavier-uniform
//! weights and zero biases (as the authors initialise them), trained by Adam on the mean
//! squared error. Members differ only by their initial weights and by the minibatches they
//! draw, which is what makes the ensemble an approximate posterior for Thompson sampling.
//!
//! All parameters of one member live in one flat `Vec<f32>` (per layer: the weight matrix,
//! `fan_in × fan_out` row-major, then the bias), so Adam is a single loop and the state
//! serialises as plain vectors. A member's whole Adam step (forward, backward, Adam) runs
//! in one function compiled for the CPU's vector unit (AVX-512F, AVX2 + FMA, AVX or scalar,
//! chosen at run time), its products through [`crate::kernel`]'s unpacked micro-kernel and
//! Adam applied to each tile of a weight gradient as the product finishes it; the numbers
//! are bit for bit those of the earlier path through `matrixmultiply`'s SGEMM, which stays
//! as [`TrainKernel::Reference`] to compare against. The single-input pass the maximiser
//! calls thousands of times per plan is also compiled for AVX2 / AVX / NEON and picked at
//! run time (`multiversion`). Members train in parallel with rayon, each with its own seeded
//! RNG, so results do not depend on the number of threads.

use multiversion::multiversion;
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{check_finite, invalid, Error, Result};
use crate::interrupt::Interrupt;
use crate::kernel::{self, Simd, Strided};
use crate::limits::{self, at_most, check_memory, ensemble_bytes};

/// Settings of an ensemble. Defaults are the authors' (the paper's code). Missing fields take
/// their default when read from Python (the byte format of a saved learner, which holds
/// every field in order, is not affected).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnsembleConfig {
    /// Number of members N.
    pub n_members: usize,
    /// Width of each hidden layer.
    pub hidden: Vec<usize>,
    /// Adam learning rate.
    pub lr: f32,
    /// Minibatch size each member draws per step.
    pub batch_size: usize,
    /// Slope of LeakyReLU for negative inputs.
    pub leaky_slope: f32,
    /// Adam β₁.
    pub beta1: f32,
    /// Adam β₂.
    pub beta2: f32,
    /// Adam ε.
    pub eps: f32,
    /// Scale β of each member's randomised prior function (Osband et al., "Randomized Prior
    /// Functions for Deep Reinforcement Learning", 2018): a member predicts
    /// `f_θ(x) + β p(x)`, where `p` is a network of the same shape with fixed random
    /// weights, drawn once per member, and only `f_θ` is trained (on `y − β p(x)`). Where
    /// there is no data the members keep disagreeing as their priors do, so sampling one of
    /// them keeps exploring there. 0 (the authors'): no prior.
    pub prior_scale: f32,
}

impl Default for EnsembleConfig {
    fn default() -> Self {
        Self {
            n_members: 10,
            hidden: vec![128, 128],
            lr: 1e-3,
            batch_size: 30,
            leaky_slope: 0.01,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            prior_scale: 0.0,
        }
    }
}

impl EnsembleConfig {
    /// Checks every setting, naming the one at fault.
    pub fn validate(&self) -> Result<()> {
        if self.n_members == 0 {
            return Err(invalid("n_members", "expected at least 1 member"));
        }
        at_most("n_members", self.n_members, limits::MAX_MEMBERS)?;
        at_most("hidden", self.hidden.len(), limits::MAX_DEPTH).map_err(|_| {
            invalid(
                "hidden",
                format!(
                    "expected at most {} hidden layers (the engine's limit), got {}",
                    limits::MAX_DEPTH,
                    self.hidden.len()
                ),
            )
        })?;
        if let Some((i, &w)) = self
            .hidden
            .iter()
            .enumerate()
            .find(|(_, &w)| w > limits::MAX_WIDTH)
        {
            return Err(invalid(
                format!("hidden[{i}]"),
                format!(
                    "expected a layer width of at most {} (the engine's limit), got {w}",
                    limits::MAX_WIDTH
                ),
            ));
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return Err(invalid(
                "hidden",
                format!(
                    "expected one or more positive layer widths, got {:?}",
                    self.hidden
                ),
            ));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(invalid(
                "lr",
                format!("expected a positive learning rate, got {}", self.lr),
            ));
        }
        if self.batch_size == 0 {
            return Err(invalid("batch_size", "expected a positive minibatch size"));
        }
        at_most("batch_size", self.batch_size, limits::MAX_BATCH)?;
        if !(self.leaky_slope.is_finite() && self.leaky_slope >= 0.0 && self.leaky_slope < 1.0) {
            return Err(invalid(
                "leaky_slope",
                format!("expected a slope in [0, 1), got {}", self.leaky_slope),
            ));
        }
        let betas_ok = |b: f32| b.is_finite() && (0.0..1.0).contains(&b);
        if !betas_ok(self.beta1) || !betas_ok(self.beta2) {
            return Err(invalid(
                "betas",
                format!(
                    "expected Adam betas in [0, 1), got ({}, {})",
                    self.beta1, self.beta2
                ),
            ));
        }
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return Err(invalid(
                "eps",
                format!("expected a positive Adam epsilon, got {}", self.eps),
            ));
        }
        if !(self.prior_scale.is_finite() && self.prior_scale >= 0.0) {
            return Err(invalid(
                "prior_scale",
                format!("expected a finite scale >= 0, got {}", self.prior_scale),
            ));
        }
        Ok(())
    }

    /// [`EnsembleConfig::validate`], and the limits on an ensemble of this configuration
    /// over `input_dim` features: at most [`limits::MAX_INPUT_DIM`] of them, a parameter
    /// count that fits a `usize`, and memory within [`limits::MAX_MEMORY_BYTES`].
    pub fn validate_for(&self, input_dim: usize) -> Result<()> {
        self.validate()?;
        if input_dim == 0 {
            return Err(invalid("input_dim", "expected at least 1 input feature"));
        }
        at_most("input_dim", input_dim, limits::MAX_INPUT_DIM)?;
        if limits::n_params(input_dim, &self.hidden).is_none() {
            return Err(invalid("hidden", "the parameter count overflows"));
        }
        check_memory(
            "n_members",
            ensemble_bytes(self.n_members, input_dim, &self.hidden, self.batch_size),
        )
    }
}

/// One MLP with its Adam state, and its fixed random prior network (empty without one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Member {
    params: Vec<f32>,
    adam_m: Vec<f32>,
    adam_v: Vec<f32>,
    adam_t: u64,
    prior: Vec<f32>,
}

/// Layer sizes `[input, hidden…, 1]` and where each layer's weights and bias start.
#[derive(Debug, Clone, PartialEq)]
struct Layout {
    dims: Vec<usize>,
    /// Offset of layer `l`'s weights; its bias follows at `w + dims[l] * dims[l + 1]`.
    offsets: Vec<usize>,
    n_params: usize,
}

impl Layout {
    fn new(input_dim: usize, hidden: &[usize]) -> Self {
        let mut dims = Vec::with_capacity(hidden.len() + 2);
        dims.push(input_dim);
        dims.extend_from_slice(hidden);
        dims.push(1);
        let mut offsets = Vec::with_capacity(dims.len() - 1);
        let mut n = 0;
        for l in 0..dims.len() - 1 {
            offsets.push(n);
            n += dims[l] * dims[l + 1] + dims[l + 1];
        }
        Self {
            dims,
            offsets,
            n_params: n,
        }
    }

    fn n_layers(&self) -> usize {
        self.dims.len() - 1
    }

    /// `(weights, bias)` ranges of layer `l` inside the flat parameter vector.
    fn ranges(&self, l: usize) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let (fi, fo) = (self.dims[l], self.dims[l + 1]);
        let w = self.offsets[l];
        (w..w + fi * fo, w + fi * fo..w + fi * fo + fo)
    }
}

/// Which implementation [`Ensemble::train_with`] trains the members with. Both give the
/// same numbers, bit for bit (see [`crate::kernel`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum TrainKernel {
    /// [`TrainKernel::Fused`] unless a weight matrix holds more than
    /// [`FUSED_MAX_WEIGHTS`] entries, then [`TrainKernel::Reference`] (the default). The
    /// micro-kernel reads the weights in place, unpacked: it pays while a layer's weights
    /// stay in the core's nearest caches, and `matrixmultiply`'s packed products are
    /// faster once they do not (`benchmarks/kernel_widths.py`). Both give the same numbers.
    #[default]
    Auto,
    /// One function per member step compiled for the CPU's vector unit, products through
    /// [`crate::kernel`]'s micro-kernel, at any width.
    Fused,
    /// The products through `matrixmultiply`'s SGEMM, the rest in portable code: the
    /// implementation before the fused kernel, kept to compare against.
    Reference,
    /// [`TrainKernel::Fused`] compiled for a chosen vector unit rather than the best this
    /// CPU has (for the tests and the speed comparison); one the CPU lacks is refused.
    /// The numbers are the reference's only where the variant's multiply-add is fused or
    /// not as `matrixmultiply`'s is on this CPU.
    FusedOn(kernel::Isa),
}

/// The most entries a weight matrix may hold for [`TrainKernel::Auto`] to train through the
/// fused kernel: 512 × 512 (1 MiB of float32, about what the nearest private cache holds).
/// Measured by `benchmarks/kernel_widths.py` (README, "Speed"): at hidden widths of 64 and
/// 128 the fused kernel is the faster, at 256 and 512 the two are within about 10 % of each
/// other, at 768 and 1024 `matrixmultiply` is clearly faster.
pub const FUSED_MAX_WEIGHTS: usize = 512 * 512;

/// N reward models trained together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ensemble {
    config: EnsembleConfig,
    input_dim: usize,
    members: Vec<Member>,
    /// Adam steps taken so far, per member (a reset member starts again at 0).
    train_steps: u64,
}

/// `c = a · b (+ c if accumulate)`, `a` is `m × k`, `b` is `k × n`, row-major, either of
/// them optionally stored transposed.
#[allow(clippy::too_many_arguments)]
fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    a_t: bool,
    b: &[f32],
    b_t: bool,
    c: &mut [f32],
    accumulate: bool,
) {
    debug_assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n);
    let (rsa, csa) = if a_t { (1, m) } else { (k, 1) };
    let (rsb, csb) = if b_t { (1, k) } else { (n, 1) };
    let beta = if accumulate { 1.0 } else { 0.0 };
    // SAFETY: the slices hold at least the elements the strides address (asserted above
    // in debug builds, guaranteed by the callers' buffer sizes), and `c` does not alias.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// Dot product with eight independent accumulators so the compiler can vectorise it.
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for j in 0..8 {
            acc[j] += x[j] * y[j];
        }
    }
    let mut s: f32 = acc.iter().sum();
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// `y += alpha * x`.
#[inline(always)]
fn axpy(alpha: f32, x: &[f32], y: &mut [f32]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

fn xavier_params(layout: &Layout, rng: &mut Pcg64) -> Vec<f32> {
    let mut p = vec![0.0f32; layout.n_params];
    for l in 0..layout.n_layers() {
        let (fi, fo) = (layout.dims[l], layout.dims[l + 1]);
        let bound = (6.0 / (fi + fo) as f64).sqrt();
        let (w, _b) = layout.ranges(l);
        for v in &mut p[w] {
            *v = rng.random_range(-bound..bound) as f32;
        }
    }
    p
}

/// A prior network: Xavier weights and, unlike a fresh member, random biases in [-1, 1]
/// for the hidden layers. With zero biases a LeakyReLU network is positively homogeneous
/// (a cone through the origin), which a trained member cancels with a linear trend; the
/// biases put its kinks inside the normalised input box, where they shape the posterior.
fn prior_params(layout: &Layout, rng: &mut Pcg64) -> Vec<f32> {
    let mut p = xavier_params(layout, rng);
    for l in 0..layout.n_layers() - 1 {
        let (_, b) = layout.ranges(l);
        for v in &mut p[b] {
            *v = rng.random_range(-1.0..1.0);
        }
    }
    p
}

impl Member {
    /// Fresh Xavier weights and Adam state; with `prior`, a prior network drawn after them
    /// (so an ensemble without priors draws exactly what it always drew).
    fn new(layout: &Layout, rng: &mut Pcg64, prior: bool) -> Self {
        let params = xavier_params(layout, rng);
        Self {
            params,
            adam_m: vec![0.0; layout.n_params],
            adam_v: vec![0.0; layout.n_params],
            adam_t: 0,
            prior: if prior {
                prior_params(layout, rng)
            } else {
                Vec::new()
            },
        }
    }
}

/// Buffers one member needs for a minibatch step, reused across its steps.
struct Workspace {
    x: Vec<f32>,
    y: Vec<f32>,
    /// Pre-activations per layer (`batch × dims[l + 1]`).
    z: Vec<Vec<f32>>,
    /// Activations per hidden layer (`batch × dims[l + 1]`), the input for layer `l + 1`.
    a: Vec<Vec<f32>>,
    dz: Vec<f32>,
    /// The fused kernel's error of the layer below while `dz` still holds this layer's.
    dz_prev: Vec<f32>,
    da: Vec<f32>,
    grad: Vec<f32>,
    /// The fused kernel's transposed error `dZᵀ` and back-propagated `dAᵀ` (`width × bt`).
    dzt: Vec<f32>,
    dat: Vec<f32>,
    /// The minibatch padded to a whole number of vectors (the rows of `dzt`, `dat`).
    bt: usize,
}

impl Workspace {
    fn new(layout: &Layout, batch: usize) -> Self {
        let nl = layout.n_layers();
        let widest = *layout.dims.iter().max().unwrap_or(&1);
        // 16 lanes at most (AVX-512); padding to them suits every variant.
        let bt = batch.div_ceil(16) * 16;
        Self {
            dz: vec![0.0; bt * widest],
            dz_prev: vec![0.0; bt * widest],
            da: vec![0.0; bt * widest],
            dzt: vec![0.0; widest * bt],
            dat: vec![0.0; widest * bt],
            bt,
            x: vec![0.0; batch * layout.dims[0]],
            y: vec![0.0; batch],
            z: (0..nl)
                .map(|l| vec![0.0; batch * layout.dims[l + 1]])
                .collect(),
            a: (0..nl)
                .map(|l| vec![0.0; batch * layout.dims[l + 1]])
                .collect(),
            grad: vec![0.0; layout.n_params],
        }
    }
}

/// Forward pass of one member over `b` rows of `x`, filling `ws.z` and `ws.a`.
fn forward_batch(
    layout: &Layout,
    params: &[f32],
    slope: f32,
    x: &[f32],
    b: usize,
    ws: &mut Workspace,
) {
    let nl = layout.n_layers();
    for l in 0..nl {
        let (fi, fo) = (layout.dims[l], layout.dims[l + 1]);
        let (wr, br) = layout.ranges(l);
        let (w, bias) = (&params[wr], &params[br]);
        let input: &[f32] = if l == 0 { x } else { &ws.a[l - 1][..b * fi] };
        let z = &mut ws.z[l][..b * fo];
        if fo == 1 {
            // The scalar output: one dot product per row (a GEMM with n = 1 wastes its kernel).
            for (zr, row) in z.iter_mut().zip(input.chunks_exact(fi)) {
                *zr = bias[0] + dot(row, w);
            }
        } else {
            for row in z.chunks_exact_mut(fo) {
                row.copy_from_slice(bias);
            }
            gemm(b, fi, fo, input, false, w, false, z, true);
        }
        if l + 1 < nl {
            let a = &mut ws.a[l][..b * fo];
            for (ai, &zi) in a.iter_mut().zip(ws.z[l][..b * fo].iter()) {
                *ai = if zi > 0.0 { zi } else { slope * zi };
            }
        }
    }
}

/// One Adam step of one member on the minibatch already in `ws.x`, `ws.y`. Returns the
/// minibatch loss before the step.
fn train_step(
    layout: &Layout,
    cfg: &EnsembleConfig,
    m: &mut Member,
    b: usize,
    ws: &mut Workspace,
) -> f32 {
    let nl = layout.n_layers();
    let x = std::mem::take(&mut ws.x);
    forward_batch(layout, &m.params, cfg.leaky_slope, &x, b, ws);
    // d(mean squared error)/d(prediction), as torch's MSELoss(reduction="mean").
    let mut loss = 0.0f32;
    let out = &ws.z[nl - 1][..b];
    for i in 0..b {
        let e = out[i] - ws.y[i];
        loss += e * e;
        ws.dz[i] = 2.0 * e / b as f32;
    }
    loss /= b as f32;
    for l in (0..nl).rev() {
        let (fi, fo) = (layout.dims[l], layout.dims[l + 1]);
        let (wr, br) = layout.ranges(l);
        let input: &[f32] = if l == 0 { &x } else { &ws.a[l - 1][..b * fi] };
        let dz = &ws.dz[..b * fo];
        let (gw, gb) = ws.grad[wr.start..br.end].split_at_mut(wr.len());
        // dW = inputᵀ · dZ and db = Σ_rows dZ
        gb.copy_from_slice(&dz[..fo]);
        for row in dz[fo..].chunks_exact(fo) {
            axpy(1.0, row, gb);
        }
        if fo == 1 {
            gw.fill(0.0);
            for (row, &d) in input.chunks_exact(fi).zip(dz) {
                axpy(d, row, gw);
            }
        } else {
            gemm(fi, b, fo, input, true, dz, false, gw, false);
        }
        if l > 0 {
            // dA_prev = dZ · Wᵀ, then dZ_prev = dA_prev ⊙ leaky'(Z_prev)
            let w = &m.params[wr];
            let da = &mut ws.da[..b * fi];
            if fo == 1 {
                for (row, &d) in da.chunks_exact_mut(fi).zip(dz) {
                    for (r, &wi) in row.iter_mut().zip(w) {
                        *r = d * wi;
                    }
                }
            } else {
                gemm(b, fo, fi, dz, false, w, true, da, false);
            }
            let zp = &ws.z[l - 1][..b * fi];
            for i in 0..b * fi {
                ws.dz[i] = if zp[i] > 0.0 {
                    ws.da[i]
                } else {
                    cfg.leaky_slope * ws.da[i]
                };
            }
        }
    }
    ws.x = x;
    m.adam_t += 1;
    adam_update(cfg, m, &ws.grad);
    loss
}

/// One Adam update of `m` with gradient `grad`, bias-corrected as `torch.optim.Adam`:
/// `p -= lr / (1 - β₁ᵗ) · m / (sqrt(v) / sqrt(1 - β₂ᵗ) + ε)`. (The division by
/// `sqrt(1 - β₂ᵗ)` is a multiplication by its inverse here: it differs from torch by at most
/// an ulp and spares one of the two divisions that bound this loop.)
#[inline(always)]
fn adam_update(cfg: &EnsembleConfig, m: &mut Member, grad: &[f32]) {
    let adam = AdamStep::new(cfg, m.adam_t);
    adam.apply(&mut m.params, &mut m.adam_m, &mut m.adam_v, grad);
}

/// Adam's constants for step `t`.
struct AdamStep {
    step: f32,
    inv_bc2_sqrt: f32,
    b1: f32,
    b2: f32,
    eps: f32,
}

impl AdamStep {
    fn new(cfg: &EnsembleConfig, t: u64) -> Self {
        let t = t as i32;
        Self {
            step: cfg.lr / (1.0 - cfg.beta1.powi(t)),
            inv_bc2_sqrt: 1.0 / (1.0 - cfg.beta2.powi(t)).sqrt(),
            b1: cfg.beta1,
            b2: cfg.beta2,
            eps: cfg.eps,
        }
    }

    /// The update of the parameters `p` with moments `m`, `v` and gradient `g`.
    #[inline(always)]
    fn apply(&self, p: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32]) {
        let (b1, b2, eps, step, inv_bc2_sqrt) =
            (self.b1, self.b2, self.eps, self.step, self.inv_bc2_sqrt);
        for (((p, mm), vv), &g) in p.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(g) {
            *mm = b1 * *mm + (1.0 - b1) * g;
            *vv = b2 * *vv + (1.0 - b2) * g * g;
            *p -= step * *mm / (vv.sqrt() * inv_bc2_sqrt + eps);
        }
    }
}

/// Adam on each finished tile of a weight gradient, while the tile is in the nearest cache
/// (and its divisions overlap the next tile's multiply-adds). Pointers, since the product
/// writes the gradient through one while this reads it.
struct AdamTiles<'a> {
    adam: &'a AdamStep,
    p: *mut f32,
    m: *mut f32,
    v: *mut f32,
    g: *const f32,
    ld: usize,
}

impl kernel::Epilogue for AdamTiles<'_> {
    #[inline(always)]
    fn tile(&mut self, i: usize, j: usize, rows: usize, cols: usize) {
        for r in i..i + rows {
            let at = r * self.ld + j;
            // SAFETY: the product calls this only for its output's tiles, inside the
            // `fi × fo` layer these pointers start (checked by the caller's slices); the
            // gradient's tile is written and no longer referenced.
            unsafe {
                self.adam.apply(
                    std::slice::from_raw_parts_mut(self.p.add(at), cols),
                    std::slice::from_raw_parts_mut(self.m.add(at), cols),
                    std::slice::from_raw_parts_mut(self.v.add(at), cols),
                    std::slice::from_raw_parts(self.g.add(at), cols),
                );
            }
        }
    }
}

/// [`forward_batch`] through the fused kernel's products (same numbers).
///
/// # Safety
/// `S`'s CPU features are present.
#[inline(always)]
unsafe fn forward_fused<S: Simd>(
    layout: &Layout,
    params: &[f32],
    slope: f32,
    x: &[f32],
    b: usize,
    ws: &mut Workspace,
) {
    let nl = layout.n_layers();
    for l in 0..nl {
        let (fi, fo) = (layout.dims[l], layout.dims[l + 1]);
        let (wr, br) = layout.ranges(l);
        let (w, bias) = (&params[wr], &params[br]);
        let input: &[f32] = if l == 0 {
            &x[..b * fi]
        } else {
            &ws.a[l - 1][..b * fi]
        };
        let z = &mut ws.z[l][..b * fo];
        if fo == 1 {
            for (zr, row) in z.iter_mut().zip(input.chunks_exact(fi)) {
                *zr = bias[0] + dot(row, w);
            }
        } else {
            for row in z.chunks_exact_mut(fo) {
                row.copy_from_slice(bias);
            }
            let a = Strided {
                ptr: input.as_ptr(),
                rs: fi,
                cs: 1,
            };
            let (w, c) = (w.as_ptr(), z.as_mut_ptr());
            S::mm(b, fi, fo, a, w, fo, c, fo, true, &mut kernel::NoEpilogue);
        }
        if l + 1 < nl {
            let a = &mut ws.a[l][..b * fo];
            for (ai, &zi) in a.iter_mut().zip(ws.z[l][..b * fo].iter()) {
                *ai = if zi > 0.0 { zi } else { slope * zi };
            }
        }
    }
}

/// `dz = da ⊙ leaky'(z)`, as zipped slices so that it compiles to a vector select (an
/// indexed loop over three buffers keeps its bounds checks and branches on the sign).
#[inline(always)]
fn leaky_backward(slope: f32, z: &[f32], da: &[f32], dz: &mut [f32]) {
    for ((d, &zi), &ai) in dz.iter_mut().zip(z).zip(da) {
        *d = if zi > 0.0 { ai } else { slope * ai };
    }
}

/// [`train_step`] through the fused kernel: the same operations in the same order, the
/// products through [`kernel::gemm`], the back-propagated error `dZ · Wᵀ` computed as
/// `(W · dZᵀ)ᵀ` so that no weight matrix is read down its columns.
///
/// # Safety
/// `S`'s CPU features are present.
#[inline(always)]
unsafe fn train_step_fused<S: Simd>(
    layout: &Layout,
    cfg: &EnsembleConfig,
    m: &mut Member,
    b: usize,
    ws: &mut Workspace,
) -> f32 {
    let nl = layout.n_layers();
    let x = std::mem::take(&mut ws.x);
    forward_fused::<S>(layout, &m.params, cfg.leaky_slope, &x, b, ws);
    let mut loss = 0.0f32;
    let out = &ws.z[nl - 1][..b];
    for i in 0..b {
        let e = out[i] - ws.y[i];
        loss += e * e;
        ws.dz[i] = 2.0 * e / b as f32;
    }
    loss /= b as f32;
    let bt = ws.bt;
    m.adam_t += 1;
    let adam = AdamStep::new(cfg, m.adam_t);
    // Adam runs on each tile of a weight gradient as the product finishes it (one block of
    // the shared index, as a minibatch of at most 256 rows is); each layer's error is
    // propagated back first, through the weights before their update.
    let adam_in_tiles = b <= kernel::KC;
    for l in (0..nl).rev() {
        let (fi, fo) = (layout.dims[l], layout.dims[l + 1]);
        let (wr, br) = layout.ranges(l);
        let input: &[f32] = if l == 0 {
            &x[..b * fi]
        } else {
            &ws.a[l - 1][..b * fi]
        };
        let dz = &ws.dz[..b * fo];
        let gb = &mut ws.grad[br.clone()];
        gb.copy_from_slice(&dz[..fo]);
        for row in dz[fo..].chunks_exact(fo) {
            axpy(1.0, row, gb);
        }
        if l > 0 {
            // dZ_prev (into `dz_prev`) = (dZ · Wᵀ) ⊙ leaky'(Z_prev).
            let w = &m.params[wr.clone()];
            let zp = &ws.z[l - 1][..b * fi];
            let slope = cfg.leaky_slope;
            if fo == 1 {
                let da = &mut ws.da[..b * fi];
                for (row, &d) in da.chunks_exact_mut(fi).zip(dz) {
                    for (r, &wi) in row.iter_mut().zip(w) {
                        *r = d * wi;
                    }
                }
                leaky_backward(slope, zp, da, &mut ws.dz_prev[..b * fi]);
            } else {
                // dZᵀ (fo × bt; the rows of `ws.dz` past `b` are stale but finite and reach
                // only the padding columns of dZᵀ and dAᵀ, which no output reads), then
                // dAᵀ = W · dZᵀ (fi × bt), then dA = (dAᵀ)ᵀ.
                let dzt = &mut ws.dzt[..fo * bt];
                kernel::transpose::<S>(bt, fo, ws.dz.as_ptr(), fo, dzt.as_mut_ptr(), bt);
                let a = Strided {
                    ptr: w.as_ptr(),
                    rs: fo,
                    cs: 1,
                };
                let dat = &mut ws.dat[..fi * bt];
                let (dzt, c) = (dzt.as_ptr(), dat.as_mut_ptr());
                S::mm(
                    fi,
                    fo,
                    bt,
                    a,
                    dzt,
                    bt,
                    c,
                    bt,
                    false,
                    &mut kernel::NoEpilogue,
                );
                let da = &mut ws.da[..bt * fi];
                kernel::transpose::<S>(fi, bt, dat.as_ptr(), bt, da.as_mut_ptr(), fi);
                leaky_backward(slope, zp, &da[..b * fi], &mut ws.dz_prev[..b * fi]);
            }
        }
        let dz = &ws.dz[..b * fo];
        let gw = &mut ws.grad[wr.clone()];
        let mut adam_done = false;
        if fo == 1 {
            gw.fill(0.0);
            for (row, &d) in input.chunks_exact(fi).zip(dz) {
                axpy(d, row, gw);
            }
        } else {
            // dW = inputᵀ · dZ: input read as its transpose (element (i, r) at r·fi + i).
            let a = Strided {
                ptr: input.as_ptr(),
                rs: 1,
                cs: fi,
            };
            let (dzp, g) = (dz.as_ptr(), gw.as_mut_ptr());
            if adam_in_tiles {
                let mut tiles = AdamTiles {
                    adam: &adam,
                    p: m.params[wr.clone()].as_mut_ptr(),
                    m: m.adam_m[wr.clone()].as_mut_ptr(),
                    v: m.adam_v[wr.clone()].as_mut_ptr(),
                    g,
                    ld: fo,
                };
                S::mm(fi, b, fo, a, dzp, fo, g, fo, false, &mut tiles);
                adam_done = true;
            } else {
                S::mm(fi, b, fo, a, dzp, fo, g, fo, false, &mut kernel::NoEpilogue);
            }
        }
        let (p, mm, vv) = (&mut m.params, &mut m.adam_m, &mut m.adam_v);
        if !adam_done {
            let r = wr.clone();
            adam.apply(
                &mut p[r.clone()],
                &mut mm[r.clone()],
                &mut vv[r],
                &ws.grad[wr],
            );
        }
        let r = br.clone();
        adam.apply(
            &mut p[r.clone()],
            &mut mm[r.clone()],
            &mut vv[r],
            &ws.grad[br],
        );
        if l > 0 {
            std::mem::swap(&mut ws.dz, &mut ws.dz_prev);
        }
    }
    ws.x = x;
    loss
}

/// Copies minibatch `idx` (all rows when `b == n`) of `x`, `y` into `ws.x`, `ws.y`.
#[inline(always)]
fn draw_minibatch(x: &[f32], y: &[f32], d: usize, b: usize, mrng: &mut Pcg64, ws: &mut Workspace) {
    let n = y.len();
    if b == n {
        ws.x[..n * d].copy_from_slice(x);
        ws.y[..n].copy_from_slice(y);
    } else {
        for (r, idx) in sample(mrng, n, b).into_iter().enumerate() {
            ws.x[r * d..(r + 1) * d].copy_from_slice(&x[idx * d..(idx + 1) * d]);
            ws.y[r] = y[idx];
        }
    }
}

/// What one member's training needs: the data, the step count and the member's RNG seed.
struct MemberJob<'a> {
    layout: &'a Layout,
    cfg: &'a EnsembleConfig,
    x: &'a [f32],
    y: &'a [f32],
    d: usize,
    b: usize,
    steps: usize,
    interrupt: Interrupt<'a>,
}

/// `job.steps` Adam steps of member `m` through the reference path (`matrixmultiply`);
/// `None` when interrupted, else the last step's loss.
fn train_member_reference(job: &MemberJob<'_>, m: &mut Member, seed: u64) -> Option<f32> {
    let (layout, cfg, b) = (job.layout, job.cfg, job.b);
    let mut mrng = Pcg64::seed_from_u64(seed);
    let mut ws = Workspace::new(layout, b);
    let mut last = 0.0;
    for _ in 0..job.steps {
        if job.interrupt.raised() {
            return None;
        }
        draw_minibatch(job.x, job.y, job.d, b, &mut mrng, &mut ws);
        if !m.prior.is_empty() {
            // The trained network fits what the fixed prior leaves: y − β p(x).
            let xs = std::mem::take(&mut ws.x);
            forward_batch(layout, &m.prior, cfg.leaky_slope, &xs, b, &mut ws);
            ws.x = xs;
            let out = &ws.z[layout.n_layers() - 1][..b];
            for (yi, &p) in ws.y[..b].iter_mut().zip(out) {
                *yi -= cfg.prior_scale * p;
            }
        }
        last = train_step(layout, cfg, m, b, &mut ws);
    }
    Some(last)
}

/// [`train_member_reference`] through the fused kernel (the same numbers).
///
/// # Safety
/// `S`'s CPU features are present.
#[inline(always)]
unsafe fn train_member_fused<S: Simd>(
    job: &MemberJob<'_>,
    m: &mut Member,
    seed: u64,
) -> Option<f32> {
    let (layout, cfg, b) = (job.layout, job.cfg, job.b);
    let mut mrng = Pcg64::seed_from_u64(seed);
    let mut ws = Workspace::new(layout, b);
    let mut last = 0.0;
    for _ in 0..job.steps {
        if job.interrupt.raised() {
            return None;
        }
        draw_minibatch(job.x, job.y, job.d, b, &mut mrng, &mut ws);
        if !m.prior.is_empty() {
            let xs = std::mem::take(&mut ws.x);
            forward_fused::<S>(layout, &m.prior, cfg.leaky_slope, &xs, b, &mut ws);
            ws.x = xs;
            let out = &ws.z[layout.n_layers() - 1][..b];
            for (yi, &p) in ws.y[..b].iter_mut().zip(out) {
                *yi -= cfg.prior_scale * p;
            }
        }
        last = train_step_fused::<S>(layout, cfg, m, b, &mut ws);
    }
    Some(last)
}

kernel::multiversioned! {
    /// [`train_member_fused`] for this CPU's vector unit.
    fn train_member_dispatch(job: &MemberJob<'_>, m: &mut Member, seed: u64) -> Option<f32>
        = train_member_fused;
}

/// [`forward_fused`] over `rows` rows, the output written to `out` (plus `beta` times the
/// prior's where `prior` is not empty): one member's predictions.
///
/// # Safety
/// `S`'s CPU features are present.
#[inline(always)]
unsafe fn predict_rows_fused<S: Simd>(
    layout: &Layout,
    m: &Member,
    cfg: &EnsembleConfig,
    xs: &[f32],
    rows: usize,
    ws: &mut Workspace,
    out: &mut Vec<f32>,
) {
    let last = layout.n_layers() - 1;
    forward_fused::<S>(layout, &m.params, cfg.leaky_slope, xs, rows, ws);
    let at = out.len();
    out.extend_from_slice(&ws.z[last][..rows]);
    if !m.prior.is_empty() {
        forward_fused::<S>(layout, &m.prior, cfg.leaky_slope, xs, rows, ws);
        for (p, &q) in out[at..].iter_mut().zip(&ws.z[last][..rows]) {
            *p += cfg.prior_scale * q;
        }
    }
}

kernel::multiversioned! {
    /// [`predict_rows_fused`] for this CPU's vector unit.
    fn predict_rows(
        layout: &Layout,
        m: &Member,
        cfg: &EnsembleConfig,
        xs: &[f32],
        rows: usize,
        ws: &mut Workspace,
        out: &mut Vec<f32>,
    ) -> () = predict_rows_fused;
}

/// Value and input gradient of one member at one input, using the buffers of `sc`.
#[multiversion(targets("x86_64+avx2+fma", "x86_64+avx", "aarch64+neon"))]
fn value_and_input_grad(
    params: &[f32],
    slope: f32,
    x: &[f32],
    sc: &mut Scratch,
    want_grad: bool,
) -> f32 {
    let layout = &sc.layout;
    let nl = layout.n_layers();
    // Forward: z_l = b_l + Σ_i a_i W_l[i, :] (row axpy form, contiguous rows).
    sc.act.clear();
    sc.act.extend_from_slice(x);
    for l in 0..nl {
        let fo = layout.dims[l + 1];
        let (wr, br) = layout.ranges(l);
        let w = &params[wr];
        let z = &mut sc.zs[l];
        z.copy_from_slice(&params[br]);
        let fi = sc.act.len();
        // Four weight rows per pass over z: a quarter of the loads and stores of z.
        let mut i = 0;
        while i + 4 <= fi {
            let a = &sc.act[i..i + 4];
            let rows = &w[i * fo..(i + 4) * fo];
            let (r0, rest) = rows.split_at(fo);
            let (r1, rest) = rest.split_at(fo);
            let (r2, r3) = rest.split_at(fo);
            let (a0, a1, a2, a3) = (a[0], a[1], a[2], a[3]);
            for ((((zo, &w0), &w1), &w2), &w3) in z.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
                *zo += a0 * w0 + a1 * w1 + a2 * w2 + a3 * w3;
            }
            i += 4;
        }
        for (k, &ai) in sc.act[i..].iter().enumerate() {
            axpy(ai, &w[(i + k) * fo..(i + k + 1) * fo], z);
        }
        if l + 1 < nl {
            sc.act.clear();
            sc.act
                .extend(z.iter().map(|&v| if v > 0.0 { v } else { slope * v }));
        }
    }
    let value = sc.zs[nl - 1][0];
    if want_grad {
        // Backward from the scalar output: d/dz_L = 1; dA_prev[i] = W[i, :] · dZ.
        sc.dz.clear();
        sc.dz.push(1.0);
        for l in (0..nl).rev() {
            let (fi, fo) = (layout.dims[l], layout.dims[l + 1]);
            let (wr, _) = layout.ranges(l);
            let w = &params[wr];
            sc.da.clear();
            if fo == 1 {
                let d0 = sc.dz[0];
                sc.da.extend(w.iter().map(|&wi| wi * d0));
            } else {
                sc.da
                    .extend((0..fi).map(|i| dot(&w[i * fo..(i + 1) * fo], &sc.dz)));
            }
            if l > 0 {
                for (d, &z) in sc.da.iter_mut().zip(sc.zs[l - 1].iter()) {
                    if z <= 0.0 {
                        *d *= slope;
                    }
                }
            }
            std::mem::swap(&mut sc.dz, &mut sc.da);
        }
        // sc.dz now holds d(value)/d(input).
    }
    value
}

/// Which model(s) a prediction uses: one member, or the ensemble mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Head {
    Member(usize),
    Mean,
}

impl Ensemble {
    /// A fresh ensemble over inputs of `input_dim` features.
    pub fn new(config: EnsembleConfig, input_dim: usize, rng: &mut Pcg64) -> Result<Self> {
        config.validate_for(input_dim)?;
        let layout = Layout::new(input_dim, &config.hidden);
        let prior = config.prior_scale > 0.0;
        let members = (0..config.n_members)
            .map(|_| Member::new(&layout, rng, prior))
            .collect();
        Ok(Self {
            config,
            input_dim,
            members,
            train_steps: 0,
        })
    }

    /// The vector unit `kernel` trains this ensemble on: `None` for the reference path.
    fn vector_unit_for(&self, kernel: TrainKernel) -> Result<Option<kernel::Isa>> {
        Ok(match kernel {
            TrainKernel::Auto if self.widest_weights() > FUSED_MAX_WEIGHTS => None,
            TrainKernel::Auto | TrainKernel::Fused => Some(kernel::Isa::detect()),
            TrainKernel::Reference => None,
            TrainKernel::FusedOn(isa) if isa.available() => Some(isa),
            TrainKernel::FusedOn(isa) => {
                return Err(invalid(
                    "kernel",
                    format!("this CPU lacks the features of {}", isa.name()),
                ))
            }
        })
    }

    /// Entries of the largest weight matrix.
    fn widest_weights(&self) -> usize {
        let l = self.layout();
        l.dims.windows(2).map(|w| w[0] * w[1]).max().unwrap_or(0)
    }

    fn layout(&self) -> Layout {
        Layout::new(self.input_dim, &self.config.hidden)
    }

    pub fn config(&self) -> &EnsembleConfig {
        &self.config
    }

    pub fn input_dim(&self) -> usize {
        self.input_dim
    }

    pub fn n_members(&self) -> usize {
        self.members.len()
    }

    /// Number of `train` steps taken so far (each step updates every member once).
    pub fn train_steps(&self) -> u64 {
        self.train_steps
    }

    /// Whether every member's vectors have the sizes the configuration implies (a check
    /// for states read from bytes).
    pub fn is_consistent(&self) -> bool {
        if self.config.validate_for(self.input_dim).is_err() {
            return false;
        }
        let n = self.n_params();
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        self.members.len() == self.config.n_members
            && self.members.iter().all(|m| {
                let prior = if self.config.prior_scale > 0.0 { n } else { 0 };
                m.params.len() == n
                    && m.adam_m.len() == n
                    && m.adam_v.len() == n
                    && m.prior.len() == prior
                    && finite(&m.params)
                    && finite(&m.adam_m)
                    && finite(&m.adam_v)
                    && m.adam_v.iter().all(|&v| v >= 0.0)
                    && finite(&m.prior)
            })
    }

    /// Makes one weight non-finite (for the tests of loading hostile states).
    #[cfg(test)]
    pub(crate) fn poison(&mut self) {
        self.members[0].params[0] = f32::NAN;
    }

    /// Parameters per member.
    pub fn n_params(&self) -> usize {
        self.layout().n_params
    }

    /// Re-initialises member `k`: fresh Xavier weights, zero biases, fresh Adam state.
    pub fn reset_member(&mut self, k: usize, rng: &mut Pcg64) -> Result<()> {
        if k >= self.members.len() {
            return Err(invalid(
                "member",
                format!(
                    "expected a member index below {}, got {k}",
                    self.members.len()
                ),
            ));
        }
        let layout = self.layout();
        self.members[k] = Member::new(&layout, rng, self.config.prior_scale > 0.0);
        Ok(())
    }

    fn check_inputs(&self, name: &str, x: &[f32], n: usize) -> Result<()> {
        if x.len() != n * self.input_dim {
            return Err(invalid(
                name,
                format!(
                    "expected {n} rows of {} features ({} values), got {} values",
                    self.input_dim,
                    n * self.input_dim,
                    x.len()
                ),
            ));
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(invalid(
                name,
                format!("expected finite values, got {} at flat index {i}", x[i]),
            ));
        }
        Ok(())
    }

    /// Trains every member for `steps` Adam steps, each step on a minibatch of
    /// `batch_size` rows drawn without replacement from `x` (all rows when there are fewer).
    /// `x` is `n × input_dim` row-major, `y` has `n` targets. Returns the mean minibatch
    /// loss of the last step over members. At most [`limits::MAX_TRAIN_STEPS`] steps.
    pub fn train(&mut self, x: &[f32], y: &[f32], steps: usize, rng: &mut Pcg64) -> Result<f32> {
        self.train_interruptible(x, y, steps, rng, Interrupt::NEVER)
    }

    /// [`Ensemble::train`], checking `interrupt` before every Adam step of every member.
    /// An interrupted call returns [`Error::Interrupted`] with the members part-trained:
    /// a caller that must leave the ensemble unchanged trains a copy (as the bindings and
    /// [`crate::bandit::SequentialBandit::observe`] do).
    pub fn train_interruptible(
        &mut self,
        x: &[f32],
        y: &[f32],
        steps: usize,
        rng: &mut Pcg64,
        interrupt: Interrupt<'_>,
    ) -> Result<f32> {
        self.train_with(x, y, steps, rng, interrupt, TrainKernel::default())
    }

    /// [`Ensemble::train_interruptible`] through a chosen implementation (both give the
    /// same numbers; the reference is kept for the tests and the speed comparison).
    pub fn train_with(
        &mut self,
        x: &[f32],
        y: &[f32],
        steps: usize,
        rng: &mut Pcg64,
        interrupt: Interrupt<'_>,
        kernel: TrainKernel,
    ) -> Result<f32> {
        at_most("steps", steps, limits::MAX_TRAIN_STEPS)?;
        let isa = self.vector_unit_for(kernel)?;
        let n = y.len();
        if n == 0 {
            return Err(invalid("y", "expected at least one training sample"));
        }
        self.check_inputs("x", x, n)?;
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(invalid(
                "y",
                format!("expected finite targets, got {} at index {i}", y[i]),
            ));
        }
        for (name, v) in [("x", x), ("y", y)] {
            if let Some(i) = v.iter().position(|v| v.abs() > limits::MAX_ABS_VALUE) {
                return Err(invalid(
                    name,
                    format!(
                        "expected values of magnitude at most {:e} (their squares must stay \
                         finite in float32; scale them), got {:e} at index {i}",
                        limits::MAX_ABS_VALUE,
                        v[i]
                    ),
                ));
            }
        }
        if steps == 0 {
            return Ok(f32::NAN);
        }
        let layout = self.layout();
        let job = MemberJob {
            layout: &layout,
            cfg: &self.config,
            x,
            y,
            d: self.input_dim,
            b: self.config.batch_size.min(n),
            steps,
            interrupt,
        };
        let seeds: Vec<u64> = (0..self.members.len()).map(|_| rng.random()).collect();
        let losses: Vec<f32> = self
            .members
            .par_iter_mut()
            .zip(seeds)
            .map(|(m, seed)| match isa {
                // SAFETY: `isa` is available (checked above).
                Some(isa) => unsafe { train_member_dispatch(isa, &job, m, seed) },
                None => train_member_reference(&job, m, seed),
            })
            .collect::<Option<Vec<f32>>>()
            .ok_or(Error::Interrupted)?;
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        if !losses.iter().all(|l| l.is_finite())
            || !self
                .members
                .iter()
                .all(|m| finite(&m.params) && finite(&m.adam_v))
        {
            // The members are part-trained and unusable: a caller that must keep the
            // ensemble restores its copy on this error, as on an interrupt.
            return Err(invalid(
                "y",
                "training diverged (a non-finite loss or weight): scale the inputs and \
                 targets, or lower lr",
            ));
        }
        self.train_steps += steps as u64;
        Ok(losses.iter().sum::<f32>() / losses.len() as f32)
    }

    /// Predictions of every member for `n` rows: `n_members × n`, member-major.
    pub fn predict_members(&self, x: &[f32], n: usize) -> Result<Vec<f32>> {
        self.check_inputs("x", x, n)?;
        // The output (f32 here, f64 in Python) within the engine's memory limit.
        let out = (self.members.len() as u64).saturating_mul((n as u64).saturating_mul(12));
        check_memory("x", out)?;
        let layout = self.layout();
        let out: Vec<Vec<f32>> = self
            .members
            .par_iter()
            .map(|m| {
                let mut preds = Vec::with_capacity(n);
                let chunk = 256;
                let mut ws = Workspace::new(&layout, chunk.min(n).max(1));
                for start in (0..n).step_by(chunk) {
                    let rows = chunk.min(n - start);
                    let xs = &x[start * self.input_dim..(start + rows) * self.input_dim];
                    // SAFETY: `detect` found the variant's features.
                    unsafe {
                        predict_rows(
                            kernel::Isa::detect(),
                            &layout,
                            m,
                            &self.config,
                            xs,
                            rows,
                            &mut ws,
                            &mut preds,
                        )
                    };
                }
                preds
            })
            .collect();
        Ok(out.concat())
    }

    /// Predictions of one head for `n` rows.
    pub fn predict(&self, head: Head, x: &[f32], n: usize) -> Result<Vec<f32>> {
        match head {
            Head::Member(k) => {
                self.check_member(k)?;
                self.check_inputs("x", x, n)?;
                let mut sc = Scratch::new(self);
                let d = self.input_dim;
                Ok((0..n)
                    .map(|r| {
                        let xr = &x[r * d..(r + 1) * d];
                        self.member_value_grad(&self.members[k], xr, &mut sc, false)
                    })
                    .collect())
            }
            Head::Mean => {
                let all = self.predict_members(x, n)?;
                let nm = self.members.len() as f32;
                Ok((0..n)
                    .map(|r| (0..self.members.len()).map(|k| all[k * n + r]).sum::<f32>() / nm)
                    .collect())
            }
        }
    }

    fn check_member(&self, k: usize) -> Result<()> {
        if k >= self.members.len() {
            return Err(invalid(
                "member",
                format!(
                    "expected a member index below {}, got {k}",
                    self.members.len()
                ),
            ));
        }
        Ok(())
    }

    /// Value of `head` at one input and its gradient with respect to that input
    /// (written into `grad`, `input_dim` entries). No validation: the hot path of the
    /// maximiser; the public checked form is [`Ensemble::value_and_gradient`].
    pub(crate) fn value_grad_unchecked(
        &self,
        head: Head,
        x: &[f32],
        grad: &mut [f32],
        sc: &mut Scratch,
    ) -> f32 {
        match head {
            Head::Member(k) => {
                let v = self.member_value_grad(&self.members[k], x, sc, true);
                grad.copy_from_slice(&sc.dz);
                v
            }
            Head::Mean => {
                let nm = self.members.len() as f32;
                grad.fill(0.0);
                let mut v = 0.0;
                for m in &self.members {
                    v += self.member_value_grad(m, x, sc, true);
                    axpy(1.0 / nm, &sc.dz, grad);
                }
                v / nm
            }
        }
    }

    /// Value of member `m` at one input — its network plus its scaled prior — and, with
    /// `want_grad`, its input gradient in `sc.dz`.
    fn member_value_grad(&self, m: &Member, x: &[f32], sc: &mut Scratch, want_grad: bool) -> f32 {
        let slope = self.config.leaky_slope;
        let v = value_and_input_grad(&m.params, slope, x, sc, want_grad);
        if m.prior.is_empty() {
            return v;
        }
        let beta = self.config.prior_scale;
        if !want_grad {
            return v + beta * value_and_input_grad(&m.prior, slope, x, sc, false);
        }
        // The network's gradient waits in `dz_net` while the prior's is computed in `dz`
        // (both buffers are kept: no allocation per call).
        std::mem::swap(&mut sc.dz, &mut sc.dz_net);
        let p = value_and_input_grad(&m.prior, slope, x, sc, true);
        axpy(beta, &sc.dz, &mut sc.dz_net);
        std::mem::swap(&mut sc.dz, &mut sc.dz_net);
        v + beta * p
    }

    /// Checked value and input gradient of `head` at one input.
    pub fn value_and_gradient(&self, head: Head, x: &[f32]) -> Result<(f32, Vec<f32>)> {
        if let Head::Member(k) = head {
            self.check_member(k)?;
        }
        self.check_inputs("x", x, 1)?;
        let mut g = vec![0.0; self.input_dim];
        let mut sc = Scratch::new(self);
        let v = self.value_grad_unchecked(head, x, &mut g, &mut sc);
        Ok((v, g))
    }
}

/// Reusable buffers for single-input evaluations of one ensemble's members.
pub struct Scratch {
    layout: Layout,
    zs: Vec<Vec<f32>>,
    act: Vec<f32>,
    dz: Vec<f32>,
    /// A member's network gradient while its prior's is computed in `dz`.
    dz_net: Vec<f32>,
    da: Vec<f32>,
}

impl Scratch {
    /// Whether these buffers were made for an ensemble shaped like `e`.
    pub fn fits(&self, e: &Ensemble) -> bool {
        let d = &self.layout.dims;
        d[0] == e.input_dim && d[1..d.len() - 1] == e.config.hidden[..]
    }

    /// Buffers sized for `e`.
    pub fn new(e: &Ensemble) -> Self {
        let layout = e.layout();
        let zs = (0..layout.n_layers())
            .map(|l| vec![0.0; layout.dims[l + 1]])
            .collect();
        Self {
            layout,
            zs,
            act: Vec::new(),
            dz: Vec::new(),
            dz_net: Vec::new(),
            da: Vec::new(),
        }
    }
}

/// The ensemble as version 1 of the saved-learner format holds it (before randomised prior
/// functions): read by [`crate::bandit::SequentialBandit::from_bytes`] and upgraded to a
/// prior-free ensemble that behaves exactly as it did.
pub(crate) mod v1 {
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Deserialize)]
    pub struct EnsembleConfig {
        pub n_members: usize,
        pub hidden: Vec<usize>,
        pub lr: f32,
        pub batch_size: usize,
        pub leaky_slope: f32,
        pub beta1: f32,
        pub beta2: f32,
        pub eps: f32,
    }

    #[derive(Debug, Deserialize)]
    pub struct Member {
        pub params: Vec<f32>,
        pub adam_m: Vec<f32>,
        pub adam_v: Vec<f32>,
        pub adam_t: u64,
    }

    #[derive(Debug, Deserialize)]
    pub struct Ensemble {
        pub config: EnsembleConfig,
        pub input_dim: usize,
        pub members: Vec<Member>,
        pub train_steps: u64,
    }
}

impl From<v1::EnsembleConfig> for EnsembleConfig {
    fn from(c: v1::EnsembleConfig) -> Self {
        Self {
            n_members: c.n_members,
            hidden: c.hidden,
            lr: c.lr,
            batch_size: c.batch_size,
            leaky_slope: c.leaky_slope,
            beta1: c.beta1,
            beta2: c.beta2,
            eps: c.eps,
            prior_scale: 0.0,
        }
    }
}

impl From<v1::Ensemble> for Ensemble {
    fn from(e: v1::Ensemble) -> Self {
        Self {
            config: e.config.into(),
            input_dim: e.input_dim,
            members: e
                .members
                .into_iter()
                .map(|m| Member {
                    params: m.params,
                    adam_m: m.adam_m,
                    adam_v: m.adam_v,
                    adam_t: m.adam_t,
                    prior: Vec::new(),
                })
                .collect(),
            train_steps: e.train_steps,
        }
    }
}

/// Checks a flat `f64` matrix and converts it to `f32`.
pub fn to_f32(name: &str, x: &[f64]) -> Result<Vec<f32>> {
    check_finite(name, x)?;
    Ok(x.iter().map(|&v| v as f32).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ens(input_dim: usize, seed: u64) -> (Ensemble, Pcg64) {
        let mut rng = Pcg64::seed_from_u64(seed);
        let e = Ensemble::new(EnsembleConfig::default(), input_dim, &mut rng).unwrap();
        (e, rng)
    }

    #[test]
    fn targets_whose_squares_overflow_and_diverging_training_are_refused() {
        let (mut e, mut rng) = ens(1, 0);
        let x = [0.1f32, 0.5, -0.3];
        let err = e.train(&x, &[3e38, 0.0, 1.0], 5, &mut rng).unwrap_err();
        assert!(
            err.to_string().contains("y: expected values of magnitude"),
            "{err}"
        );
        let err = e
            .train(&[1e20, 0.0, 1.0], &[0.0, 0.0, 1.0], 5, &mut rng)
            .unwrap_err();
        assert!(err.to_string().starts_with("x: "), "{err}");
        assert_eq!(e.train_steps(), 0);
        // A learning rate this large sends the weights past float32 within a few steps.
        let cfg = EnsembleConfig {
            lr: 1e30,
            ..EnsembleConfig::default()
        };
        let mut e = Ensemble::new(cfg, 1, &mut rng).unwrap();
        let err = e.train(&x, &[1e14, -1e14, 1e14], 20, &mut rng).unwrap_err();
        assert!(err.to_string().contains("training diverged"), "{err}");
        assert_eq!(e.train_steps(), 0);
        // Large but representable targets still train to a finite loss.
        let (mut e, mut rng) = ens(1, 1);
        let loss = e.train(&x, &[1e12, -1e12, 5e11], 20, &mut rng).unwrap();
        assert!(loss.is_finite(), "{loss}");
    }

    #[test]
    fn xavier_init_respects_bounds_and_zero_biases() {
        let (e, _) = ens(4, 0);
        let layout = e.layout();
        for m in &e.members {
            for l in 0..layout.n_layers() {
                let (fi, fo) = (layout.dims[l], layout.dims[l + 1]);
                let bound = (6.0 / (fi + fo) as f32).sqrt();
                let (w, b) = layout.ranges(l);
                assert!(m.params[w].iter().all(|v| v.abs() <= bound));
                assert!(m.params[b].iter().all(|&v| v == 0.0));
            }
        }
        assert_ne!(e.members[0].params, e.members[1].params);
    }

    #[test]
    fn input_gradient_matches_finite_differences() {
        let (mut e, mut rng) = ens(5, 1);
        // Train a little so biases are not zero and some units are negative.
        let x: Vec<f32> = (0..200)
            .map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0)
            .collect();
        let y: Vec<f32> = (0..40).map(|i| (i as f32 / 10.0).sin()).collect();
        e.train(&x, &y, 50, &mut rng).unwrap();
        let p = [0.3f32, -0.2, 0.7, 0.1, -0.5];
        for head in [Head::Member(3), Head::Mean] {
            let (_, g) = e.value_and_gradient(head, &p).unwrap();
            for i in 0..5 {
                let h = 1e-2f32;
                let mut a = p;
                let mut b = p;
                a[i] += h;
                b[i] -= h;
                let fa = e.predict(head, &a, 1).unwrap()[0] as f64;
                let fb = e.predict(head, &b, 1).unwrap()[0] as f64;
                let fd = (fa - fb) / (2.0 * h as f64);
                assert!(
                    (fd - g[i] as f64).abs() < 2e-2 * (1.0 + fd.abs()),
                    "head {head:?} dim {i}: fd {fd} analytic {}",
                    g[i]
                );
            }
        }
    }

    fn with_prior(input_dim: usize, seed: u64, prior_scale: f32) -> (Ensemble, Pcg64) {
        let mut rng = Pcg64::seed_from_u64(seed);
        let cfg = EnsembleConfig {
            prior_scale,
            ..EnsembleConfig::default()
        };
        (Ensemble::new(cfg, input_dim, &mut rng).unwrap(), rng)
    }

    #[test]
    fn prior_functions_fit_the_data_and_keep_members_apart_away_from_it() {
        // Data on x0 in [-0.2, 0.2] only; predictions compared far from it (x0 = ±1).
        let spread_far = |prior_scale: f32| {
            let (mut e, mut rng) = with_prior(2, 4, prior_scale);
            let mut x = Vec::new();
            let mut y = Vec::new();
            for _ in 0..200 {
                let (a, b): (f32, f32) = (rng.random_range(-0.2..0.2), rng.random_range(-1.0..1.0));
                x.extend([a, b]);
                y.push(a + 0.5 * b);
            }
            for _ in 0..20 {
                e.train(&x, &y, 100, &mut rng).unwrap();
            }
            let mean = e.predict(Head::Mean, &x, 200).unwrap();
            let mse = mean
                .iter()
                .zip(&y)
                .map(|(p, t)| (p - t).powi(2))
                .sum::<f32>()
                / 200.0;
            let far = [1.0f32, 0.0, -1.0, 0.0];
            let p = e.predict_members(&far, 2).unwrap();
            let std = |j: usize| {
                let v: Vec<f32> = (0..e.n_members()).map(|k| p[k * 2 + j]).collect();
                let m = v.iter().sum::<f32>() / v.len() as f32;
                (v.iter().map(|a| (a - m).powi(2)).sum::<f32>() / v.len() as f32).sqrt()
            };
            (mse, 0.5 * (std(0) + std(1)))
        };
        let (mse0, far0) = spread_far(0.0);
        let (mse1, far1) = spread_far(1.0);
        assert!(mse0 < 0.01 && mse1 < 0.01, "fit: {mse0} {mse1}");
        assert!(
            far1 > 2.0 * far0,
            "spread away from the data: prior {far1}, none {far0}"
        );
    }

    #[test]
    fn input_gradient_with_priors_matches_finite_differences() {
        let (mut e, mut rng) = with_prior(3, 5, 2.0);
        let x: Vec<f32> = (0..90)
            .map(|i| ((i * 13 % 61) as f32 / 30.0) - 1.0)
            .collect();
        let y: Vec<f32> = (0..30).map(|i| (i as f32 / 7.0).cos()).collect();
        e.train(&x, &y, 30, &mut rng).unwrap();
        let p = [0.2f32, -0.6, 0.4];
        for head in [Head::Member(1), Head::Mean] {
            let (v, g) = e.value_and_gradient(head, &p).unwrap();
            assert!((v - e.predict(head, &p, 1).unwrap()[0]).abs() < 1e-5);
            for i in 0..3 {
                let h = 1e-2f32;
                let (mut a, mut b) = (p, p);
                a[i] += h;
                b[i] -= h;
                let fd = (e.predict(head, &a, 1).unwrap()[0] as f64
                    - e.predict(head, &b, 1).unwrap()[0] as f64)
                    / (2.0 * h as f64);
                assert!(
                    (fd - g[i] as f64).abs() < 2e-2 * (1.0 + fd.abs()),
                    "head {head:?} dim {i}: fd {fd} analytic {}",
                    g[i]
                );
            }
        }
    }

    #[test]
    fn batched_and_single_predictions_agree() {
        let (e, _) = ens(3, 2);
        let x: Vec<f32> = (0..30).map(|i| (i as f32 * 0.1).cos()).collect();
        let all = e.predict_members(&x, 10).unwrap();
        for k in 0..e.n_members() {
            let single = e.predict(Head::Member(k), &x, 10).unwrap();
            for r in 0..10 {
                assert!((single[r] - all[k * 10 + r]).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn training_fits_a_smooth_function() {
        let (mut e, mut rng) = ens(2, 3);
        let n = 300;
        let mut x = Vec::new();
        let mut y = Vec::new();
        for _ in 0..n {
            let a: f32 = rng.random_range(-1.0..1.0);
            let b: f32 = rng.random_range(-1.0..1.0);
            x.extend([a, b]);
            y.push((2.0 * a).sin() + b * b);
        }
        let before = e.train(&x, &y, 1, &mut rng).unwrap();
        let after = (0..20)
            .map(|_| e.train(&x, &y, 100, &mut rng).unwrap())
            .last()
            .unwrap();
        assert!(after < 0.02, "loss {before} -> {after}");
        let mean = e.predict(Head::Mean, &x, n).unwrap();
        let mse: f32 = mean
            .iter()
            .zip(&y)
            .map(|(p, t)| (p - t).powi(2))
            .sum::<f32>()
            / n as f32;
        assert!(mse < 0.02, "mean mse {mse}");
    }

    #[test]
    fn reset_member_gives_fresh_weights_and_adam_state() {
        let (mut e, mut rng) = ens(2, 4);
        let x = vec![0.1f32, 0.2, 0.3, 0.4];
        e.train(&x, &[1.0, 2.0], 5, &mut rng).unwrap();
        assert_eq!(e.members[1].adam_t, 5);
        let before = e.members[1].params.clone();
        e.reset_member(1, &mut rng).unwrap();
        assert_ne!(e.members[1].params, before);
        assert_eq!(e.members[1].adam_t, 0);
        assert!(e.members[1].adam_m.iter().all(|&v| v == 0.0));
        assert_eq!(e.members[0].adam_t, 5);
        assert!(e.reset_member(10, &mut rng).is_err());
    }

    #[test]
    fn training_is_deterministic_and_thread_count_independent() {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let (mut e, mut rng) = ens(3, 5);
                let x: Vec<f32> = (0..300).map(|i| (i as f32 * 0.37).sin()).collect();
                let y: Vec<f32> = (0..100).map(|i| (i as f32 * 0.11).cos()).collect();
                e.train(&x, &y, 30, &mut rng).unwrap();
                e
            })
        };
        assert_eq!(run(1), run(3));
    }

    /// Every bit of every member (weights, Adam moments, prior) and the returned loss.
    fn bits(e: &Ensemble, loss: f32) -> Vec<u32> {
        let mut out = vec![loss.to_bits()];
        for m in &e.members {
            for v in [&m.params, &m.adam_m, &m.adam_v, &m.prior] {
                out.extend(v.iter().map(|x| x.to_bits()));
            }
        }
        out
    }

    #[test]
    fn fused_kernel_trains_bit_for_bit_as_the_reference() {
        // Shapes that reach every path: the authors' (2 × 128, minibatch 30), odd widths
        // (tail columns and rows), a layer wider than matrixmultiply's 256-term blocks,
        // fewer rows than the minibatch, a minibatch of 1, one of more than 256 rows (its
        // weight gradients summed in two blocks, Adam after them), randomised priors.
        let cases: [(usize, &[usize], usize, usize, f32); 7] = [
            (3, &[40, 24], 300, 400, 0.0),
            (11, &[128, 128], 30, 200, 0.0),
            (3, &[5, 7], 30, 100, 0.0),
            (300, &[300, 70], 17, 80, 1.0),
            (2, &[64, 33], 30, 12, 0.0),
            (4, &[19], 1, 50, 0.5),
            (6, &[128, 128, 128], 30, 300, 2.0),
        ];
        for (d, hidden, batch, n, prior_scale) in cases {
            let cfg = EnsembleConfig {
                n_members: 3,
                hidden: hidden.to_vec(),
                batch_size: batch,
                prior_scale,
                ..EnsembleConfig::default()
            };
            let x: Vec<f32> = (0..n * d).map(|i| (i as f32 * 0.713).sin()).collect();
            let y: Vec<f32> = (0..n).map(|i| (i as f32 * 0.29).cos() * 3.0).collect();
            let run = |kernel: TrainKernel| {
                let mut rng = Pcg64::seed_from_u64(9);
                let mut e = Ensemble::new(cfg.clone(), d, &mut rng).unwrap();
                let mut loss = 0.0;
                for _ in 0..3 {
                    loss = e
                        .train_with(&x, &y, 20, &mut rng, Interrupt::NEVER, kernel)
                        .unwrap();
                }
                (bits(&e, loss), e)
            };
            let (reference, _) = run(TrainKernel::Reference);
            let (fused, e) = run(TrainKernel::Fused);
            let compare = |a: &[u32], b: &[u32], what: &str| {
                let differ = a.iter().zip(b).filter(|(x, y)| x != y).count();
                assert_eq!(
                    differ,
                    0,
                    "input {d}, hidden {hidden:?}, batch {batch}, {what}: {differ} of {} \
                     values differ",
                    a.len()
                );
            };
            let here = kernel::Isa::detect();
            compare(&fused, &reference, here.name());
            // Every variant this CPU can run: those that fuse the multiply-add as this
            // CPU's matrixmultiply does give its numbers, the others agree with each other.
            let fuses = |isa: kernel::Isa| {
                !matches!(isa, kernel::Isa::Avx | kernel::Isa::Scalar { fused: false })
            };
            let mut unfused: Option<Vec<u32>> = None;
            for isa in kernel::Isa::all().into_iter().filter(|i| i.available()) {
                let (got, _) = run(TrainKernel::FusedOn(isa));
                if fuses(isa) == fuses(here) {
                    compare(&got, &reference, isa.name());
                } else if let Some(u) = &unfused {
                    compare(&got, u, isa.name());
                } else {
                    unfused = Some(got);
                }
            }
            // Predictions through the fused forward pass agree with the single-input pass.
            let p = e.predict_members(&x[..5 * d], 5).unwrap();
            let single = e.predict(Head::Member(2), &x[..5 * d], 5).unwrap();
            for r in 0..5 {
                assert!((p[2 * 5 + r] - single[r]).abs() <= 1e-4 * (1.0 + single[r].abs()));
            }
        }
    }

    #[test]
    fn transposes_of_every_variant_are_exact() {
        for isa in kernel::Isa::all().into_iter().filter(|i| i.available()) {
            for (rows, cols) in [(32, 128), (17, 5), (128, 32), (1, 40), (48, 19)] {
                let src: Vec<f32> = (0..rows * cols).map(|i| i as f32).collect();
                let mut dst = vec![-1.0f32; rows * cols];
                // SAFETY: `isa` is available; both buffers hold rows × cols elements.
                unsafe { kernel::transpose_on(isa, rows, cols, &src, &mut dst) };
                for i in 0..rows {
                    for j in 0..cols {
                        assert_eq!(dst[j * rows + i], src[i * cols + j], "{}", isa.name());
                    }
                }
            }
        }
    }

    #[test]
    fn auto_trains_through_the_fused_kernel_until_a_weight_matrix_outgrows_the_cache() {
        let unit = |d: usize, hidden: &[usize]| {
            let cfg = EnsembleConfig {
                n_members: 1,
                hidden: hidden.to_vec(),
                ..EnsembleConfig::default()
            };
            let mut rng = Pcg64::seed_from_u64(0);
            let e = Ensemble::new(cfg, d, &mut rng).unwrap();
            e.vector_unit_for(TrainKernel::Auto).unwrap()
        };
        let fused = Some(kernel::Isa::detect());
        assert_eq!(unit(11, &[128, 128]), fused);
        assert_eq!(unit(11, &[512, 512]), fused);
        assert_eq!(unit(11, &[513, 512]), None);
        assert_eq!(unit(1024, &[300]), None); // the first layer counts too
    }

    #[test]
    fn bad_inputs_are_rejected_with_the_argument_name() {
        let (mut e, mut rng) = ens(2, 6);
        let err = e
            .train(&[0.0, 1.0, 2.0], &[1.0, 2.0], 1, &mut rng)
            .unwrap_err();
        assert!(err.to_string().starts_with("x:"), "{err}");
        let err = e.train(&[0.0, 1.0], &[f32::NAN], 1, &mut rng).unwrap_err();
        assert!(err.to_string().starts_with("y:"), "{err}");
        let cfg = EnsembleConfig {
            hidden: vec![],
            ..Default::default()
        };
        let err = Ensemble::new(cfg, 2, &mut rng).unwrap_err();
        assert!(err.to_string().starts_with("hidden:"), "{err}");
        if let Some(&missing) = kernel::Isa::all().iter().find(|i| !i.available()) {
            let err = e
                .train_with(
                    &[0.0, 1.0],
                    &[1.0],
                    1,
                    &mut rng,
                    Interrupt::NEVER,
                    TrainKernel::FusedOn(missing),
                )
                .unwrap_err();
            assert!(err.to_string().starts_with("kernel:"), "{err}");
        }
    }
}
