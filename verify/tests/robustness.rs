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
        let opts = Options {
            time_limit_s: 20.0,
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
        for x in [2.0, 3.0, 5.0, 10.0] {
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
