//! Hostile inputs: the named cases as regression tests, and seeded mutation loops
//! over [`SequentialBandit::from_bytes`] and the settings' validation. Every input must give
//! `Ok` or an `Err` — no panic, no abort, no unbounded allocation — and a state that loads
//! must then plan, predict and observe without panicking.
//!
//! The loops run `WAYPOINT_FUZZ_CASES` cases each (default 2000; README "Reliability"):
//! `WAYPOINT_FUZZ_CASES=100000 cargo test --release --lib fuzz -- --nocapture`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use super::tests::{config, run};
use super::{BanditConfig, Bounds, Episodes, SequentialBandit, Settings};
use crate::error::Error;
use crate::interrupt::Interrupt;
use crate::limits;

fn cases() -> usize {
    std::env::var("WAYPOINT_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
}

/// A trained two-waypoint learner halfway through its second waypoint.
fn learner() -> SequentialBandit {
    let mut c = config(1, 2, 2, vec![12, 12], 3);
    c.min_samples = 2;
    c.train_steps = 5;
    c.ensemble.n_members = 3;
    c.ensemble.hidden = vec![8, 8];
    let mut b = SequentialBandit::new(c).unwrap();
    run(&mut b, 16, 1);
    b
}

/// `payload` framed as `to_bytes` frames it (magic, version, length, CRC).
fn framed(bytes: &[u8], payload: &[u8]) -> Vec<u8> {
    let mut out = bytes[..12].to_vec();
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// The learner with `edit` applied, saved without validation and loaded again.
fn load_edited(edit: impl FnOnce(&mut SequentialBandit)) -> Result<SequentialBandit, Error> {
    let mut b = learner();
    edit(&mut b);
    SequentialBandit::from_bytes(&b.to_bytes().unwrap())
}

fn refused(r: Result<SequentialBandit, Error>, name: &str) {
    let msg = r.expect_err("a hostile state loaded").to_string();
    assert!(msg.contains(name), "{msg}");
}

#[test]
fn stored_absurd_values_are_refused_on_load() {
    refused(
        load_edited(|b| b.config.n_starts = 10_000_000_000),
        "n_starts",
    );
    refused(
        load_edited(|b| b.config.random_starts = 1 << 24),
        "random_starts",
    );
    refused(
        load_edited(|b| b.config.train_steps = 1 << 62),
        "train_steps",
    );
    refused(
        load_edited(|b| b.config.maximize.max_iter = 1 << 40),
        "max_iter",
    );
    refused(
        load_edited(|b| b.config.ensemble.hidden = vec![1 << 60]),
        "hidden[0]",
    );
    refused(
        load_edited(|b| b.config.context_low = vec![0.0; 100_000_000 / 4096]),
        "context_low",
    );
    refused(
        load_edited(|b| {
            b.config.num_waypoints = 1_000_000_000;
        }),
        "num_waypoints",
    );
    refused(
        load_edited(|b| b.config.ensemble.n_members = 10_000_000),
        "n_members",
    );
    // Values inside the data: a best row out of range, a non-finite target or weight, a
    // counter past the schedule.
    refused(
        load_edited(|b| b.datasets[1].best = Some(1 << 40)),
        "dataset",
    );
    refused(load_edited(|b| b.datasets[0].y[0] = f32::NAN), "dataset");
    refused(load_edited(|b| b.ensembles[0].poison()), "ensemble");
    refused(load_edited(|b| b.episode = 1 << 40), "episode");
    refused(load_edited(|b| b.waypoint = 7), "waypoint");
}

#[test]
fn absurd_settings_are_refused_before_allocating() {
    let bounds = |ctx: usize, wp: usize| Bounds {
        context_low: vec![-1.0; ctx],
        context_high: vec![1.0; ctx],
        waypoint_low: vec![-1.0; wp],
        waypoint_high: vec![1.0; wp],
    };
    let make = |b: Bounds, s: Settings| {
        SequentialBandit::new(BanditConfig::from_settings(b, s))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    };
    let with = |f: fn(&mut Settings)| {
        let mut s = Settings::default();
        f(&mut s);
        make(bounds(3, 4), s)
    };
    assert!(with(|s| s.hidden = vec![1_000_000; 3]).starts_with("hidden[0]:"));
    assert!(with(|s| s.hidden = vec![1 << 62]).starts_with("hidden[0]:"));
    assert!(with(|s| s.n_members = 10_000_000).starts_with("n_members:"));
    assert!(with(|s| s.num_waypoints = 1_000_000_000).starts_with("num_waypoints:"));
    assert!(with(|s| s.train_steps = 1 << 62).starts_with("train_steps:"));
    assert!(with(|s| s.random_starts = 1 << 24).starts_with("random_starts:"));
    assert!(with(|s| s.n_starts = 10_000_000_000).starts_with("n_starts:"));
    assert!(with(|s| s.hidden = vec![128; 17]).starts_with("hidden:"));
    // Each size allowed, together too large: the memory estimate refuses.
    assert!(with(|s| {
        s.n_members = 1024;
        s.hidden = vec![4096; 4];
    })
    .starts_with("n_members:"));
    assert!(make(bounds(1000, 4), Settings::default()).is_empty());
    assert!(make(bounds(5000, 4), Settings::default()).starts_with("context_low:"));
    // Ensembles alone.
    let mut rng = Pcg64::seed_from_u64(0);
    let ens = |n: usize, hidden: Vec<usize>, input: usize, rng: &mut Pcg64| {
        let cfg = crate::ensemble::EnsembleConfig {
            n_members: n,
            hidden,
            ..Default::default()
        };
        crate::ensemble::Ensemble::new(cfg, input, rng)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    };
    assert!(ens(4, vec![1_000_000; 3], 14, &mut rng).starts_with("hidden[0]:"));
    assert!(ens(2, vec![1 << 62], 14, &mut rng).starts_with("hidden[0]:"));
    assert!(ens(10, vec![128, 128], 1_000_000_000_000, &mut rng).starts_with("input_dim:"));
    assert!(ens(1024, vec![4096; 16], 14, &mut rng).starts_with("n_members:"));
}

#[test]
fn failed_observations_and_sample_additions_change_nothing() {
    let mut b = learner();
    let before = b.clone();
    let i = b.current_waypoint();
    let traj = vec![0.1; 2 * (i + 1)];
    assert!(b
        .add_samples(&[0.0, 0.0], &[0.1; 8], 2, &[1.0, 1e39])
        .is_err());
    assert!(b.observe(&[0.0], &traj, 1e39).is_err());
    assert!(b.observe(&[0.0], &traj, f64::NAN).is_err());
    assert!(b.observe(&[0.0, 1.0], &traj, 1.0).is_err());
    assert_eq!(b, before);
    // An interrupted observation and an interrupted plan leave the learner as it was.
    let raised = AtomicBool::new(true);
    let it = Interrupt::new(&raised);
    assert_eq!(
        b.observe_interruptible(&[0.0], &traj, 1.0, it),
        Err(Error::Interrupted)
    );
    assert_eq!(b, before);
    let two = [traj.clone(), traj.clone()].concat();
    assert_eq!(
        b.observe_batch_interruptible(&[0.0, 0.3], &two, &[1.0, 2.0], it),
        Err(Error::Interrupted)
    );
    assert_eq!(b, before);
    assert_eq!(
        b.plan_interruptible(&[0.2], true, None, it).err(),
        Some(Error::Interrupted)
    );
    assert_eq!(b, before);
    // And then it goes on as if nothing had happened.
    let mut c = before.clone();
    let p1 = b.plan(&[0.2], true).unwrap();
    let p2 = c.plan(&[0.2], true).unwrap();
    assert_eq!(p1, p2);
    b.observe(&[0.2], &p1.trajectory, 0.5).unwrap();
    c.observe(&[0.2], &p2.trajectory, 0.5).unwrap();
    assert_eq!(b, c);
}

/// Runs `f` with an interrupt raised after `limit` (a watchdog for the fuzz loops: a
/// loaded state may describe a legal but slow learner).
fn with_deadline<T>(limit: Duration, f: impl FnOnce(Interrupt<'_>) -> T) -> T {
    let flag = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<()>();
    std::thread::scope(|s| {
        let flag = &flag;
        s.spawn(move || {
            if let Err(mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(limit) {
                flag.store(true, Ordering::Relaxed);
            }
        });
        let out = f(Interrupt::new(flag));
        drop(tx);
        out
    })
}

/// Uses a loaded learner as a caller would: plans (exploring, greedy, seeded), predicts,
/// observes. Errors are fine; panics are not (the loop catches and counts them).
fn exercise(b: &mut SequentialBandit) {
    let c = b.config().context_dim();
    let d = b.config().waypoint_dim();
    let ctx = vec![0.1; c];
    with_deadline(Duration::from_secs(2), |it| {
        for explore in [true, false] {
            if let Ok(p) = b.plan_interruptible(&ctx, explore, None, it) {
                let _ = b.predict_return(p.num_waypoints - 1, &ctx, &p.trajectory);
                let _ = b.observe_interruptible(&ctx, &p.trajectory, 0.5, it);
            }
        }
        let _ = b.plan_interruptible(&ctx, true, Some(7), it);
    });
    let traj = vec![0.0; d * b.config().num_waypoints];
    let _ = b.predict_return(0, &ctx, &traj);
    let _ = b.add_samples(&ctx, &traj, b.config().num_waypoints, &[1.0]);
}

/// Values that break sizes and floats, written over a random 8- or 4-byte field.
const NASTY_U64: [u64; 10] = [
    0,
    1,
    2,
    255,
    1 << 24,
    1 << 32,
    10_000_000_000,
    1 << 60,
    u64::MAX,
    u64::MAX / 2,
];

fn mutate(payload: &mut Vec<u8>, rng: &mut Pcg64) {
    let n = payload.len();
    match rng.random_range(0..6) {
        0 => {
            let i = rng.random_range(0..n);
            payload[i] ^= 1 << rng.random_range(0..8);
        }
        1 => {
            let i = rng.random_range(0..n);
            payload[i] = rng.random();
        }
        2 if n >= 8 => {
            let i = rng.random_range(0..n - 7);
            let v = NASTY_U64[rng.random_range(0..NASTY_U64.len())];
            payload[i..i + 8].copy_from_slice(&v.to_le_bytes());
        }
        3 if n >= 4 => {
            let i = rng.random_range(0..n - 3);
            let v = [f32::NAN, f32::INFINITY, 3e38, -1.0, 0.0][rng.random_range(0..5)];
            payload[i..i + 4].copy_from_slice(&v.to_le_bytes());
        }
        4 => payload.truncate(rng.random_range(0..n)),
        _ => {
            let i = rng.random_range(0..n);
            let extra: Vec<u8> = (0..rng.random_range(1..16)).map(|_| rng.random()).collect();
            payload.splice(i..i, extra);
        }
    }
}

#[test]
fn fuzz_mutated_states_load_or_fail_cleanly() {
    let bytes = learner().to_bytes().unwrap();
    let original = bytes[24..].to_vec();
    let mut rng = Pcg64::seed_from_u64(17);
    let (mut loaded, mut panics) = (0, 0);
    let n = cases();
    for case in 0..n {
        let mut payload = original.clone();
        for _ in 0..rng.random_range(1..4) {
            if !payload.is_empty() {
                mutate(&mut payload, &mut rng);
            }
        }
        let data = framed(&bytes, &payload);
        let outcome = std::panic::catch_unwind(|| {
            SequentialBandit::from_bytes(&data).map(|mut b| {
                exercise(&mut b);
            })
        });
        match outcome {
            Ok(Ok(())) => loaded += 1,
            Ok(Err(_)) => {}
            Err(_) => {
                panics += 1;
                eprintln!("case {case} panicked");
            }
        }
    }
    eprintln!("fuzz_mutated_states: {n} inputs, {loaded} loaded and used, {panics} panics");
    assert_eq!(panics, 0);
}

#[test]
fn fuzz_random_settings_validate_or_fail_cleanly() {
    let mut rng = Pcg64::seed_from_u64(29);
    let big = |rng: &mut Pcg64| -> usize {
        match rng.random_range(0..4) {
            0 => rng.random_range(0..4),
            1 => rng.random_range(0..300),
            2 => 1usize << rng.random_range(0..63),
            _ => NASTY_U64[rng.random_range(0..NASTY_U64.len())] as usize,
        }
    };
    let (mut accepted, mut panics) = (0, 0);
    let n = cases();
    for _ in 0..n {
        // Each size is its default or, one time in five, anything.
        let d = Settings::default();
        let pick = |rng: &mut Pcg64, default: usize| {
            if rng.random_bool(0.8) {
                default
            } else {
                big(rng)
            }
        };
        let ctx = pick(&mut rng, 3).min(10_000);
        let wp = pick(&mut rng, 4).min(10_000);
        let hidden = if rng.random_bool(0.8) {
            d.hidden.clone()
        } else {
            (0..rng.random_range(0..20))
                .map(|_| big(&mut rng))
                .collect()
        };
        let s = Settings {
            num_waypoints: pick(&mut rng, 2),
            episodes_per_waypoint: Episodes::Each(pick(&mut rng, 200)),
            n_members: pick(&mut rng, 10),
            hidden,
            batch_size: pick(&mut rng, 30),
            train_steps: pick(&mut rng, 100),
            n_starts: pick(&mut rng, 5),
            random_starts: pick(&mut rng, 0),
            max_iter: pick(&mut rng, 100),
            gripper_index: Some(big(&mut rng)).filter(|_| rng.random_bool(0.1)),
            ..d
        };
        let b = Bounds {
            context_low: vec![-1.0; ctx],
            context_high: vec![1.0; ctx],
            waypoint_low: vec![-1.0; wp],
            waypoint_high: vec![1.0; wp],
        };
        let r = std::panic::catch_unwind(|| {
            let c = BanditConfig::from_settings(b, s);
            c.validate().map(|()| c)
        });
        match r {
            Ok(Ok(c)) => {
                accepted += 1;
                assert!(c.memory_estimate() <= limits::MAX_MEMORY_BYTES);
                // Small enough to build here: build it, and check it saves and loads.
                if c.memory_estimate() < 64 << 20 {
                    let b = SequentialBandit::new(c).unwrap();
                    let back = SequentialBandit::from_bytes(&b.to_bytes().unwrap()).unwrap();
                    assert_eq!(back, b);
                }
            }
            Ok(Err(_)) => {}
            Err(_) => panics += 1,
        }
    }
    eprintln!("fuzz_random_settings: {n} settings, {accepted} accepted, {panics} panics");
    assert_eq!(panics, 0);
}
