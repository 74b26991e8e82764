//! The ensemble's training step, the fused kernel against the reference (`matrixmultiply`),
//! side by side in one run at the authors' settings (10 members, 2 × 128, minibatches of
//! 30, 100 Adam steps a call, 11 input features as the speed benchmark's waypoint 2), and
//! the single-core SGEMM rate of a large square product through each.
//!
//!     cargo run --release --example ensemble_speed [-- --reps 20 --threads 1,2 --square 1024]
//!
//! Each repetition times one `train` call (one `observe`'s worth of training) per kernel,
//! the two alternating; the medians are reported. Timings on a loaded machine are noisy:
//! compare the two columns of one run, not runs.

use _core::ensemble::{Ensemble, EnsembleConfig, TrainKernel};
use _core::interrupt::Interrupt;
use _core::kernel::{square_gflops, Isa, Product};
use rand::SeedableRng;
use rand_pcg::Pcg64;
use std::time::Instant;

fn arg(name: &str, default: &str) -> String {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
        .unwrap_or_else(|| default.to_string())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    let reps: usize = arg("--reps", "15").parse().expect("--reps: an integer");
    let threads: Vec<usize> = arg("--threads", "1,2")
        .split(',')
        .map(|t| t.parse().expect("--threads: integers separated by commas"))
        .collect();
    let square: usize = arg("--square", "1024")
        .parse()
        .expect("--square: an integer");
    // `--only fused` or `--only reference`: that kernel in both columns (for a profiler's
    // or a CPU-time counter's view of one of them).
    let only = arg("--only", "both");
    // `--rows`: the dataset the minibatches are drawn from.
    let n: usize = arg("--rows", "1000").parse().expect("--rows: an integer");
    let (d, steps) = (11usize, 100usize);
    let cfg = EnsembleConfig::default();
    // Multiply-adds of one member's step: forward and weight gradient over every layer,
    // the back-propagated error over every layer but the first; 2 flops each.
    let dims: Vec<usize> = std::iter::once(d)
        .chain(cfg.hidden.iter().copied())
        .chain(std::iter::once(1))
        .collect();
    let b = cfg.batch_size;
    let macs: usize = (0..dims.len() - 1)
        .map(|l| b * dims[l] * dims[l + 1] * if l == 0 { 2 } else { 3 })
        .sum();
    let flops = 2.0 * macs as f64 * cfg.n_members as f64 * steps as f64;
    println!(
        "kernel variant: {}; {} members, hidden {:?}, minibatch {b}, {steps} steps a call: \
         {:.3} GFLOP a call",
        Isa::detect().name(),
        cfg.n_members,
        cfg.hidden,
        flops / 1e9
    );
    let x: Vec<f32> = (0..n * d).map(|i| (i as f32 * 0.713).sin()).collect();
    let y: Vec<f32> = (0..n).map(|i| (i as f32 * 0.29).cos()).collect();
    for &t in &threads {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .expect("a thread pool");
        let kernels: Vec<TrainKernel> = match only.as_str() {
            "fused" => vec![TrainKernel::Fused, TrainKernel::Fused],
            "reference" => vec![TrainKernel::Reference, TrainKernel::Reference],
            _ => vec![TrainKernel::Reference, TrainKernel::Fused],
        };
        let mut times = vec![Vec::new(); kernels.len()];
        let mut ens: Vec<(Ensemble, Pcg64)> = kernels
            .iter()
            .map(|_| {
                let mut rng = Pcg64::seed_from_u64(1);
                (Ensemble::new(cfg.clone(), d, &mut rng).unwrap(), rng)
            })
            .collect();
        pool.install(|| {
            for rep in 0..reps + 1 {
                for (k, &kernel) in kernels.iter().enumerate() {
                    let (e, rng) = &mut ens[k];
                    let t0 = Instant::now();
                    e.train_with(&x, &y, steps, rng, Interrupt::NEVER, kernel)
                        .unwrap();
                    if rep > 0 {
                        times[k].push(t0.elapsed().as_secs_f64());
                    }
                }
            }
        });
        assert!(
            ens[0].0 == ens[1].0,
            "the two kernels trained different ensembles"
        );
        let med: Vec<f64> = times.into_iter().map(median).collect();
        println!(
            "threads {t}: reference {:.2} ms ({:.1} GFLOP/s), fused {:.2} ms ({:.1} GFLOP/s): \
             fused {:.2}x faster; the two ensembles are bit-identical",
            med[0] * 1e3,
            flops / med[0] / 1e9,
            med[1] * 1e3,
            flops / med[1] / 1e9,
            med[0] / med[1]
        );
    }
    if square == 0 {
        return;
    }
    for (name, p) in [
        ("matrixmultiply", Product::Matrixmultiply),
        ("fused micro-kernel", Product::Fused),
    ] {
        println!(
            "{square} x {square} SGEMM on one core, {name}: {:.1} GFLOP/s",
            square_gflops(p, square, 1.0)
        );
    }
}
