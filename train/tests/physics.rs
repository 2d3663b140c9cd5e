//! Physics checks of the rapier tasks: energy, an RK4 reference, thread-count independence, a golden digest, resumable state.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ::nalgebra::DMatrix;
use gpo_train::env;
use gpo_train::env::physics::articulation::{Articulation, Drive, Joint};
use gpo_train::env::physics::cartpole::{self, CartPole};
use rapier2d::prelude::{MassProperties, RigidBodyBuilder, Vector};
use sha2::{Digest, Sha256};

/// A uniform rod (1 kg, 1 m) hinged at one end, released from 1 rad.
fn pendulum(dt: f64, substeps: usize) -> Articulation {
    let mut p = Articulation::new(9.81, dt, substeps, RigidBodyBuilder::fixed());
    p.attach(
        0,
        RigidBodyBuilder::dynamic().additional_mass_properties(MassProperties::new(
            Vector::new(0.0, 0.5),
            1.0,
            1.0 / 12.0,
        )),
        Joint::Hinge {
            anchor_parent: Vector::ZERO,
            anchor_child: Vector::ZERO,
            limits: None,
        },
    );
    // Hanging down is θ = π; start 1 rad from the bottom.
    p.finish(&[std::f64::consts::PI - 1.0], &[0.0], &[]);
    p
}

fn pendulum_energy(p: &Articulation) -> f64 {
    let (theta, omega) = (p.q()[0], p.qd()[0]);
    // I about the hinge = 1/12 + 0.5² = 1/3; the centre of mass is 0.5·cos θ up.
    0.5 * omega * omega / 3.0 + 9.81 * 0.5 * theta.cos()
}

#[test]
fn a_free_pendulum_conserves_energy_within_half_a_percent_over_ten_seconds() {
    let mut p = pendulum(0.01, 4);
    let e0 = pendulum_energy(&p);
    // Swing amplitude: E ranges over m·g·l = 4.9 J between bottom and top.
    let mut worst: f64 = 0.0;
    for _ in 0..1000 {
        p.step(&Drive::default());
        worst = worst.max((pendulum_energy(&p) - e0).abs());
    }
    let scale = 9.81 * 0.5;
    eprintln!(
        "pendulum: worst energy drift {:.3e} J ({:.3}% of m·g·l)",
        worst,
        100.0 * worst / scale
    );
    assert!(worst / scale < 5e-3, "energy drift {worst} J");
    // And it really swings (no hidden damping): θ still reaches within 1 % of its amplitude.
    let mut min_theta = f64::MAX;
    for _ in 0..300 {
        p.step(&Drive::default());
        min_theta = min_theta.min(p.q()[0]);
    }
    assert!(
        (min_theta - (std::f64::consts::PI - 1.0)).abs() < 0.01,
        "{min_theta}"
    );
}

/// Cart-pole ODE (θ counter-clockwise from upright, uniform rod hinged at its end).
fn cartpole_rhs(y: [f64; 4], f: f64) -> [f64; 4] {
    let (m_c, m_p, l, g) = (
        cartpole::CART_MASS,
        cartpole::POLE_MASS,
        cartpole::HALF_LENGTH,
        cartpole::GRAVITY,
    );
    let [_, th, xd, thd] = y;
    let (s, c) = th.sin_cos();
    let i_pivot = m_p * l * l + m_p * (2.0 * l).powi(2) / 12.0;
    // [M+m, −m l c; −m l c, I] [ẍ; θ̈] = [F − m l s θ̇²; m g l s]
    let (a, b, d) = (m_c + m_p, -m_p * l * c, i_pivot);
    let r1 = f - m_p * l * s * thd * thd;
    let r2 = m_p * g * l * s;
    let det = a * d - b * b;
    [xd, thd, (d * r1 - b * r2) / det, (a * r2 - b * r1) / det]
}

fn rk4(y: [f64; 4], f: f64, h: f64) -> [f64; 4] {
    let add = |a: [f64; 4], b: [f64; 4], k: f64| [0, 1, 2, 3].map(|i| a[i] + k * b[i]);
    let k1 = cartpole_rhs(y, f);
    let k2 = cartpole_rhs(add(y, k1, h / 2.0), f);
    let k3 = cartpole_rhs(add(y, k2, h / 2.0), f);
    let k4 = cartpole_rhs(add(y, k3, h), f);
    [0, 1, 2, 3].map(|i| y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

#[test]
fn the_cartpole_matches_an_rk4_reference_within_a_centimetre_and_three_hundredths_of_a_radian() {
    let mut sim = CartPole::at([0.0, 0.1], [0.0, 0.0]);
    let mut y = [0.0, 0.1, 0.0, 0.0];
    let (mut ex, mut eth) = (0.0f64, 0.0f64);
    // One second under a varying push, control step 0.02 s; RK4 at 1 ms.
    for k in 0..50 {
        let f = 5.0 * (3.0 * k as f64 * cartpole::DT).sin();
        sim.push(f);
        for _ in 0..20 {
            y = rk4(y, f, cartpole::DT / 20.0);
        }
        let q = sim.body.q();
        ex = ex.max((q[0] - y[0]).abs());
        eth = eth.max((q[1] - y[1]).abs());
    }
    eprintln!(
        "cartpole vs RK4 over 1 s: max |Δx| {ex:.2e} m, max |Δθ| {eth:.2e} rad (θ reached {:.3})",
        y[1]
    );
    assert!(y[1].abs() > 0.3, "the reference must move: θ = {}", y[1]);
    // The pole falls through more than 4 rad in this second; 0.03 rad is under 1 % of that.
    assert!(ex < 0.01 && eth < 0.03, "Δx {ex}, Δθ {eth}");
}

fn rollout_digest(task: &str, threads: usize, seed: u64) -> String {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut e = env::make(task, 6, seed, None).unwrap();
        let a = e.spec().action.clone();
        let dim = match a {
            gpo_export::checkpoint::ActionSpace::Continuous { low, .. } => low.len(),
            _ => 1,
        };
        let mut h = Sha256::new();
        for t in 0..60 {
            // A fixed, env-dependent action pattern.
            let acts = DMatrix::from_fn(dim, 6, |i, j| ((t * 7 + i * 3 + j) as f64 * 0.37).sin());
            let s = e.step(&acts);
            let (o, st) = e.observe();
            for v in o.iter().chain(st.iter()).chain(s.reward.iter()) {
                h.update(v.to_le_bytes());
            }
            for (a, b) in s.terminated.iter().zip(&s.truncated) {
                h.update([u8::from(*a), u8::from(*b)]);
            }
        }
        format!("{:x}", h.finalize())
    })
}

/// The `-hard` variant of every simulated task.
fn hard_tasks() -> Vec<String> {
    env::physics::infos()
        .iter()
        .map(|i| format!("{}-hard", i.name))
        .collect()
}

#[test]
fn stepping_is_identical_on_one_and_two_threads() {
    for task in &hard_tasks() {
        assert_eq!(
            rollout_digest(task, 1, 3),
            rollout_digest(task, 2, 3),
            "{task}"
        );
    }
}

/// Golden digests of a seeded 60-step rollout of six envs per task (noise
/// included). A change here means the simulation changed: say why in the
/// commit and update the digests (`cargo test -p gpo-train --test physics -- --nocapture` prints them).
const GOLDEN: [(&str, &str); 6] = [
    (
        "cartpole-hard",
        "b98d2c06debf90b6cff7fbc759d4bd42a462db7ddcb4fe5b32918d4b84101537",
    ),
    (
        "inverted-double-pendulum-hard",
        "52c3509eb92db61aecfc16d289cbfea653ac7110e8870490a7bc91c1c2bd6570",
    ),
    (
        "reacher-hard",
        "1f2492c98d107d54ea009feaa448721006f5374736fe6f92bd9a2ee4db4f6ad8",
    ),
    (
        "swimmer-hard",
        "25c1253dfde375a95d82215e425cc8fafeb088f766faf4df7164f4a1569d3b26",
    ),
    (
        "hopper-hard",
        "301977a9d34a6f44a086f91d91b685d1d5b650bd0e7c58ca333516dbd5823e13",
    ),
    (
        "walker2d-hard",
        "3b9ec67443e941eba11b968e88c2d3a33c76523b4100668b328037d32508ec88",
    ),
];

#[test]
fn seeded_rollouts_match_their_golden_digests() {
    let mut bad = vec![];
    for (task, want) in GOLDEN {
        let got = rollout_digest(task, 2, 11);
        eprintln!("    (\"{task}\", \"{got}\"),");
        if got != want {
            bad.push(task);
        }
    }
    assert!(bad.is_empty(), "digests changed for {bad:?}");
}

#[test]
fn saved_state_resumes_bit_exactly_and_other_seeds_differ() {
    for task in &hard_tasks() {
        let mut a = env::make(task, 3, 5, Some(0.2)).unwrap();
        let dim = a.spec().obs_dim;
        let acts =
            |t: usize, d: usize| DMatrix::from_fn(d, 3, |i, j| ((t + i + 2 * j) as f64).cos());
        let adim = match &a.spec().action {
            gpo_export::checkpoint::ActionSpace::Continuous { low, .. } => low.len(),
            _ => 1,
        };
        for t in 0..20 {
            a.step(&acts(t, adim));
        }
        let saved = a.save_state();
        let mut b = env::make(task, 3, 999, Some(0.2)).unwrap();
        assert_ne!(a.observe().0, b.observe().0, "{task}: seeds must matter");
        b.load_state(&saved).unwrap();
        for t in 20..40 {
            let (sa, sb) = (a.step(&acts(t, adim)), b.step(&acts(t, adim)));
            assert_eq!(sa.reward, sb.reward, "{task}");
            assert_eq!(a.observe(), b.observe(), "{task}");
        }
        assert_eq!(a.observe().0.nrows(), dim);
        let mut c = env::make(task, 2, 5, None).unwrap();
        assert!(
            c.load_state(&saved).is_err(),
            "{task}: a state for 3 envs must not load into 2"
        );
    }
}

#[test]
fn variants_set_the_learner_view() {
    for (task, obs, state) in [
        ("cartpole", 4, 4),
        ("cartpole-stateless", 2, 4),
        ("inverted-double-pendulum", 8, 8),
        ("inverted-double-pendulum-medium", 5, 8),
        ("reacher-easy", 8, 10),
        ("swimmer", 8, 8),
        ("hopper-hard", 5, 11),
        ("walker2d-stateless", 8, 17),
    ] {
        let e = env::make(task, 2, 0, None).unwrap();
        assert_eq!(
            (e.spec().obs_dim, e.spec().state_dim),
            (obs, state),
            "{task}"
        );
    }
    // Stateless: the learner's view is the state's position block, exactly.
    let e = env::make("cartpole-stateless", 4, 1, None).unwrap();
    let (o, s) = e.observe();
    assert_eq!(o, s.rows(0, 2).into_owned());
    // Hard: noise of σ 0.3 (on a state of |·| ≤ 0.05 at reset), fresh each step.
    let mut e = env::make("cartpole-hard", 512, 1, None).unwrap();
    let (o, s) = e.observe();
    let d = &o - s.rows(0, 2);
    let sd = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
    assert!((sd - 0.3).abs() < 0.02, "noise σ {sd}");
    e.step(&DMatrix::zeros(1, 512));
    let (o2, s2) = e.observe();
    let d2 = &o2 - s2.rows(0, 2);
    assert!(
        d2.iter().zip(d.iter()).all(|(a, b)| a != b),
        "noise must be redrawn"
    );
    // An override replaces σ on any variant.
    let e = env::make("cartpole-stateless", 512, 1, Some(1.0)).unwrap();
    let (o, s) = e.observe();
    let d = &o - s.rows(0, 2);
    let sd = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
    assert!((sd - 1.0).abs() < 0.06, "noise σ {sd}");
}

/// Every rapier task names each observation entry with its unit and each
/// action entry with its scale, in every variant, and the names travel into
/// the checkpoint's task section (and from there into model.json).
#[test]
fn every_variant_names_its_observations_and_actions() {
    for (task, _) in gpo_train::env::tasks() {
        let Some(env) = gpo_train::env::make(&task, 1, 0, None) else {
            continue;
        };
        let spec = env.spec();
        let info = spec.task_info();
        if !gpo_train::env::accepts_noise(&task) {
            assert!(info.obs_names.is_empty(), "{task}");
            continue;
        }
        assert_eq!(info.obs_names.len(), spec.obs_dim, "{task}");
        let gpo_export::checkpoint::ActionSpace::Continuous { low, .. } = &spec.action else {
            panic!("{task} is continuous");
        };
        assert_eq!(info.action_names.len(), low.len(), "{task}");
    }
    let names = |t: &str| {
        gpo_train::env::make(t, 1, 0, None)
            .unwrap()
            .spec()
            .obs_names
            .clone()
    };
    assert_eq!(names("cartpole-hard"), ["x (m)", "theta (rad)"]);
    assert_eq!(
        names("cartpole"),
        ["x (m)", "theta (rad)", "x_dot (m/s)", "theta_dot (rad/s)"]
    );
    assert_eq!(names("inverted-double-pendulum-stateless")[1], "sin_theta1");
    let acts = gpo_train::env::make("cartpole", 1, 0, None)
        .unwrap()
        .spec()
        .action_names
        .clone();
    assert_eq!(acts, ["cart force (1 = 10 N)"]);
}
