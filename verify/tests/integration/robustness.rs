//! Sensor-noise robustness on the fixture controllers: certified where the search finds the change well below η, refuted with a re-run pair where η is below what the search finds, and the certified bound never below a found change.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use gpo_export::model::Model;
use gpo_verify::bounds::robust::{check, RobustStatus, Robustness};
use gpo_verify::bounds::Options;

fn fixture(rel: &str) -> Model {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    Model::load(&root.join(rel)).expect("fixture model")
}

fn property(m: &Model, half: f64, delta: f64, eta: f64) -> Robustness {
    Robustness {
        name: "noise".into(),
        obs_low: vec![-half; m.obs_dim],
        obs_high: vec![half; m.obs_dim],
        delta: vec![delta; m.obs_dim],
        eta: vec![eta; m.head.input_dim()],
        required: true,
    }
}

#[test]
fn robustness_of_the_fixture_controllers() {
    for (rel, half, delta) in [
        ("fixtures/logs/cartpole-hard/model.json", 0.5, 0.01),
        ("fixtures/golden/mlp/model.json", 1.0, 0.01),
    ] {
        let m = fixture(rel);
        // Figures (the README's) with GPO_EPS_BUDGET set; a short budget in
        // CI, where only the assertions matter.
        let figures = std::env::var_os("GPO_EPS_BUDGET").is_some();
        let opts = Options {
            time_limit_s: 20.0,
            max_branches: if figures { 4000 } else { 300 },
            ..Options::default()
        };
        // Measure first with a generous η, then pose η between the search's
        // largest change and the proved bound's multiple of it.
        let r = check(&m, &property(&m, half, delta, 10.0), &opts).unwrap();
        println!(
            "{rel}: whole box {:?}, bound {:?}, found {:?}, {} branches, {:.2} s",
            r.whole_box, r.bound, r.found, r.bab.branches, r.seconds
        );
        assert!(r.certified(), "{:?}", r.status);
        for (b, f) in r.bound.iter().zip(&r.found) {
            assert!(f <= b, "found {f} above the bound {b}");
        }
        let found = r.found.iter().copied().fold(0.0, f64::max);
        let multiples: &[f64] = if figures {
            &[2.0, 3.0, 5.0, 10.0]
        } else {
            &[2.0]
        };
        for &x in multiples {
            let tight = check(&m, &property(&m, half, delta, x * found), &opts).unwrap();
            println!(
                "  η = {x} × found = {:.6}: {:?}, bound {:?}, {} branches, {:.2} s",
                x * found,
                tight.status,
                tight.bound,
                tight.bab.branches,
                tight.seconds
            );
        }
        let refuted = check(&m, &property(&m, half, delta, 0.5 * found), &opts).unwrap();
        match &refuted.status {
            RobustStatus::Violated { witness } => {
                let d = (f64::from(witness.values[1]) - f64::from(witness.values[0])).abs();
                assert!(d > 0.5 * found);
            }
            other => panic!("{rel}: η = found/2 not refuted: {other:?}"),
        }
    }
}

/// The certified int8-vs-float ε on the fixture controllers, against the
/// largest difference measured.
#[test]
fn int8_epsilon_of_the_fixture_controllers() {
    use gpo_export::qmodel::QModel;
    use gpo_verify::bounds::quant::{epsilon, Goal};
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let cartpole = fixture("fixtures/logs/cartpole-hard/model.json");
    let (lo, hi) = (vec![-0.5f32; 2], vec![0.5f32; 2]);
    let obs = gpo_export::quantize::box_observations(&lo, &hi, 4000, 0);
    let q_cartpole = gpo_export::quantize::quantize(&cartpole, &obs, "test box").unwrap();
    let golden = fixture("fixtures/golden/mlp/model.json");
    let q_golden = QModel::load(&root.join("fixtures/golden/mlp-int8/qmodel.json")).unwrap();
    for (name, m, q, half) in [
        ("cartpole-hard", &cartpole, &q_cartpole, 0.5),
        ("golden mlp", &golden, &q_golden, 1.0),
    ] {
        let low = vec![-half; m.obs_dim];
        let high = vec![half; m.obs_dim];
        // The budget of the figures in the README is 10 s (`GPO_EPS_BUDGET=10`);
        // the test's default keeps CI short, and any budget gives a sound ε.
        let budget = std::env::var("GPO_EPS_BUDGET")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(2.0);
        let opts = Options {
            time_limit_s: budget,
            max_branches: 10_000_000,
            ..Options::default()
        };
        let e = epsilon(m, q, &low, &high, &Goal::Ratio(2.0), &opts).unwrap();
        println!(
            "{name}: ε {:?}, found {:?}, {} regions, {} cells, {} open, target reached {}, {:.2} s",
            e.epsilon, e.found, e.regions, e.cells, e.open, e.reached_target, e.seconds
        );
        for (eps, f) in e.epsilon.iter().zip(&e.found) {
            assert!(f <= eps, "{name}: found {f} above ε {eps}");
        }
    }
}

/// A history controller's ε is certified over the stacked box, and holds
/// for the stateful pair along episodes whose observations stay in the
/// per-step box (every window they fill is inside the stacked box).
#[test]
fn int8_epsilon_of_a_history_controller_holds_along_episodes() {
    use gpo_export::interp::{Action, Interpreter};
    use gpo_export::qinterp::QInterpreter;
    use gpo_export::qmodel::QModel;
    use gpo_verify::bounds::quant::{epsilon, Goal};
    use rand::{Rng, SeedableRng};
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let m = fixture("fixtures/golden/history/model.json");
    let q = QModel::load(&root.join("fixtures/golden/history-int8/qmodel.json")).unwrap();
    assert_eq!((m.history, q.history), (Some(3), Some(3)));
    let (low, high) = (vec![-1.0; m.obs_dim], vec![1.0; m.obs_dim]);
    let opts = Options {
        time_limit_s: 2.0,
        max_branches: 10_000_000,
        ..Options::default()
    };
    let e = epsilon(&m, &q, &low, &high, &Goal::Ratio(2.0), &opts).unwrap();
    assert!(e.epsilon.iter().all(|v| v.is_finite()), "{e:?}");
    // Witnesses are whole windows.
    assert!(e.at.iter().all(|w| w.len() == m.input_dim()), "{:?}", e.at);
    let (mut fi, mut qi) = (
        Interpreter::new(&m).unwrap(),
        QInterpreter::new(&q).unwrap(),
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut worst = 0f64;
    for _ in 0..300 {
        fi.reset();
        qi.reset();
        for _ in 0..8 {
            let o: Vec<f32> = (0..m.obs_dim)
                .map(|_| rng.gen_range(-1.0f32..=1.0))
                .collect();
            let (Action::Continuous(a), Action::Continuous(b)) =
                (fi.act(&o).unwrap(), qi.act(&o).unwrap())
            else {
                panic!("continuous head")
            };
            for (k, (x, y)) in a.iter().zip(&b).enumerate() {
                let d = f64::from((x - y).abs());
                worst = worst.max(d);
                assert!(
                    d <= e.epsilon[k],
                    "|{x} - {y}| = {d} above the certified {:?}",
                    e.epsilon
                );
            }
        }
    }
    println!(
        "history-int8 over [-1, 1]^2: ε {:?}, largest along episodes {worst:e}",
        e.epsilon
    );
    // A box outside the calibrated range is refused by slot.
    let wide = vec![100.0; m.obs_dim];
    let err = epsilon(&m, &q, &low, &wide, &Goal::Ratio(2.0), &opts).unwrap_err();
    assert!(err.to_string().contains("obs box ["), "{err}");
}
