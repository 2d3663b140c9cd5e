//! The generated controllers and the interpreter compute the same bits; both stay within a stated tolerance of exact arithmetic.
//!
//! Tolerances (measured maxima on these fixtures: 2.4e-7 and 3.1e-7, see
//! `freeze_preserves_actions.rs`, which prints them):
//! - MLP actions vs the f64 reference: `|Δ| ≤ 2e-6·(high − low)·max(1, ‖obs‖∞/3)`.
//!   Rounding in the first layer grows with the input's magnitude (first-order
//!   model: error ∝ |x|), so the bound scales beyond the operating range ±3.
//! - GRU logits vs the f64 reference: `|Δ| ≤ 2e-6·(1 + |logit|)` over 12-step
//!   sequences; the argmax agrees wherever the reference margin exceeds that.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use fixture_gru::Controller as GruController;
use fixture_history::Controller as HistoryController;
use fixture_mlp::Controller as MlpController;
use gpo_export::interp::{Action, Interpreter};
use gpo_export::model::Model;
use gpo_export::reference;
use gpo_runtime::Policy;
use proptest::prelude::*;
use std::sync::LazyLock;

static MLP: LazyLock<Model> =
    LazyLock::new(|| Model::load(&support::golden_dir("mlp").join("model.json")).unwrap());
static GRU: LazyLock<Model> =
    LazyLock::new(|| Model::load(&support::golden_dir("gru").join("model.json")).unwrap());
static HISTORY: LazyLock<Model> =
    LazyLock::new(|| Model::load(&support::golden_dir("history").join("model.json")).unwrap());

fn model(name: &str) -> &'static Model {
    match name {
        "mlp" => &MLP,
        "history" => &HISTORY,
        _ => &GRU,
    }
}

fn value() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => -3.0f32..3.0,
        2 => -1.0e3f32..1.0e3,
        1 => Just(0.0f32),
        1 => Just(-0.0f32),
    ]
}

const MLP_TOL: f64 = 2e-6;
const GRU_TOL: f64 = 2e-6;

static MLP_INT8: LazyLock<gpo_export::qmodel::QModel> = LazyLock::new(|| {
    gpo_export::qmodel::QModel::load(&support::golden_dir("mlp-int8").join("qmodel.json")).unwrap()
});

static HISTORY_INT8: LazyLock<gpo_export::qmodel::QModel> = LazyLock::new(|| {
    gpo_export::qmodel::QModel::load(&support::golden_dir("history-int8").join("qmodel.json"))
        .unwrap()
});

proptest! {
    #![proptest_config(ProptestConfig { cases: 10_000, failure_persistence: None, ..ProptestConfig::default() })]

    /// The int8 crate and the quantised interpreter: the same actions, bit
    /// for bit, inside and far outside the calibrated box (saturation), NaN included.
    #[test]
    fn mlp_int8_generated_equals_quantized_interpreter_bitwise(
        obs in prop::array::uniform8(prop_oneof![9 => value(), 1 => Just(f32::NAN)])
    ) {
        let mut interp = gpo_export::qinterp::QInterpreter::new(&MLP_INT8).unwrap();
        let generated = fixture_mlp_int8::Controller::new().act(&obs);
        let Action::Continuous(interpreted) = interp.act(&obs).unwrap() else { panic!("continuous head") };
        prop_assert_eq!(generated.map(f32::to_bits).to_vec(), interpreted.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        for (k, a) in generated.iter().enumerate() {
            prop_assert!((fixture_mlp_int8::ACTION_LOW[k]..=fixture_mlp_int8::ACTION_HIGH[k]).contains(a));
        }
    }

    /// The same for a history controller, over episodes: the window fills
    /// at the first step after a reset and shifts after.
    #[test]
    fn history_int8_generated_equals_quantized_interpreter_bitwise(
        steps in prop::collection::vec(
            (prop::array::uniform2(prop_oneof![9 => value(), 1 => Just(f32::NAN)]), prop::bool::weighted(0.2)),
            1..24,
        )
    ) {
        let mut interp = gpo_export::qinterp::QInterpreter::new(&HISTORY_INT8).unwrap();
        let mut ctrl = fixture_history_int8::Controller::new();
        for (obs, reset) in &steps {
            if *reset {
                interp.reset();
                ctrl.reset();
            }
            let generated = ctrl.act(obs);
            let Action::Continuous(interpreted) = interp.act(obs).unwrap() else { panic!("continuous head") };
            prop_assert_eq!(generated.map(f32::to_bits).to_vec(), interpreted.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        }
    }

    #[test]
    fn mlp_generated_equals_interpreter_bitwise(obs in prop::array::uniform8(value())) {
        let m = model("mlp");
        let mut interp = Interpreter::new(m).unwrap();
        let mut ctrl = MlpController::new();
        let generated = ctrl.act(&obs);
        let Action::Continuous(interpreted) = interp.act(&obs).unwrap() else { panic!("continuous head") };
        prop_assert_eq!(generated.map(f32::to_bits).to_vec(), interpreted.iter().map(|v| v.to_bits()).collect::<Vec<_>>());

        let obs64: Vec<f64> = obs.iter().map(|&v| f64::from(v)).collect();
        let want = reference::head(&m.head, &reference::model_head_input(m, &obs64, &mut vec![]));
        let (low, high) = m.head.limits().unwrap();
        for (k, (g, w)) in generated.iter().zip(&want).enumerate() {
            let range = f64::from(high[k] - low[k]);
            let scale = obs.iter().fold(1.0f64, |m, v| m.max(f64::from(v.abs()) / 3.0));
            prop_assert!((f64::from(*g) - w).abs() <= MLP_TOL * range * scale, "action {}: {} vs {}", k, g, w);
        }
    }

    #[test]
    fn gru_generated_equals_interpreter_bitwise(seq in prop::collection::vec(prop::array::uniform6(value()), 1..12)) {
        let m = model("gru");
        let mut interp = Interpreter::new(m).unwrap();
        let mut ctrl = GruController::new();
        let mut state = vec![];
        for obs in &seq {
            let generated = ctrl.act(obs);
            let logits = interp.head_input(obs).unwrap().to_vec();
            let interpreted = gpo_export::interp::apply_head(&m.head, &logits);
            prop_assert_eq!(Action::Discrete(generated), interpreted);
            // The read-only state a firmware engineer inspects is the interpreter's, bit for bit.
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
            prop_assert_eq!(bits(ctrl.state()), bits(&interp.state()[0]));

            let obs64: Vec<f64> = obs.iter().map(|&v| f64::from(v)).collect();
            let want = reference::model_head_input(m, &obs64, &mut state);
            for (g, w) in logits.iter().zip(&want) {
                prop_assert!((f64::from(*g) - w).abs() <= GRU_TOL * (1.0 + w.abs()), "logit {} vs {}", g, w);
            }
            let mut sorted = want.clone();
            sorted.sort_by(|a, b| b.total_cmp(a));
            if sorted[0] - sorted[1] > 2.0 * GRU_TOL * (1.0 + sorted[0].abs()) {
                let best = want.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0;
                prop_assert_eq!(generated, best);
            }
        }
        // The interpreter's hidden state is bit-identical too: one more step after a reset agrees.
        ctrl.reset();
        interp.reset();
        prop_assert_eq!(Action::Discrete(ctrl.act(&seq[0])), interp.act(&seq[0]).unwrap());
    }

    /// The history controller: the crate and the interpreter keep the same
    /// window through episodes and resets, act with the same bits, and both
    /// equal the memoryless `windowed()` model (what certification bounds)
    /// on that window, which is the last 3 observations padded with the
    /// episode's first.
    #[test]
    fn history_generated_equals_interpreter_and_the_windowed_model(
        seq in prop::collection::vec((prop::array::uniform2(value()), prop::bool::weighted(0.15)), 1..40)
    ) {
        let m = model("history");
        let k = m.history.unwrap();
        let windowed = m.windowed();
        let mut interp = Interpreter::new(m).unwrap();
        let mut plain = Interpreter::new(&windowed).unwrap();
        let mut ctrl = HistoryController::new();
        let mut episode: Vec<[f32; 2]> = vec![];
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
        for (obs, reset) in &seq {
            if *reset {
                ctrl.reset();
                interp.reset();
                episode.clear();
            }
            episode.push(*obs);
            let generated = ctrl.act(obs);
            let Action::Continuous(interpreted) = interp.act(obs).unwrap() else { panic!("continuous head") };
            prop_assert_eq!(bits(&generated), bits(&interpreted));
            let want: Vec<f32> = (0..k)
                .flat_map(|j| {
                    let lag = k - 1 - j;
                    episode[episode.len().saturating_sub(1 + lag)]
                })
                .collect();
            prop_assert_eq!(bits(ctrl.window()), bits(&want));
            prop_assert_eq!(bits(interp.window()), bits(&want));
            let Action::Continuous(on_window) = plain.act(&want).unwrap() else { panic!() };
            prop_assert_eq!(bits(&generated), bits(&on_window));
        }
    }

    #[test]
    fn non_finite_observations_give_in_range_actions(obs in prop::array::uniform8(prop_oneof![
        Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), Just(f32::MAX), -1.0f32..1.0,
    ])) {
        let m = model("mlp");
        let (low, high) = m.head.limits().unwrap();
        let a = MlpController::new().act(&obs);
        let Action::Continuous(b) = Interpreter::new(m).unwrap().act(&obs).unwrap() else { panic!() };
        for k in 0..2 {
            prop_assert!(a[k] >= low[k] && a[k] <= high[k], "{:?}", a);
            prop_assert_eq!(a[k].to_bits(), b[k].to_bits());
        }
    }
}

#[test]
fn gru_with_non_finite_observations_picks_a_valid_action() {
    let mut ctrl = GruController::new();
    for obs in [
        [f32::NAN; 6],
        [f32::INFINITY; 6],
        [f32::NEG_INFINITY; 6],
        [1.0; 6],
    ] {
        assert!(ctrl.act(&obs) < fixture_gru::ACTION_COUNT);
    }
}

/// `try_act` refuses a non-finite observation and leaves a recurrent and a
/// history controller exactly where they were: the next steps' actions and
/// the GRU state are those of a run that never saw it.
#[test]
fn try_act_keeps_recurrent_and_history_state_through_a_bad_observation() {
    use gpo_runtime::NonFinite;
    let obs =
        |k: usize| -> [f32; 6] { core::array::from_fn(|i| ((i + 3 * k) as f32 * 0.37).sin()) };
    let (mut clean, mut faulty) = (GruController::new(), GruController::new());
    for k in 0..6 {
        let want = clean.act(&obs(k));
        let mut bad = obs(k);
        bad[k % 6] = [f32::NAN, f32::INFINITY][k % 2];
        assert_eq!(faulty.try_act(&bad), Err(NonFinite { index: k % 6 }));
        assert_eq!(faulty.try_act(&obs(k)), Ok(want));
        assert_eq!(
            faulty.state().map(f32::to_bits),
            clean.state().map(f32::to_bits)
        );
    }
    let hobs = |k: usize| -> [f32; fixture_history::OBS_DIM] {
        core::array::from_fn(|i| ((i + 5 * k) as f32 * 0.21).cos())
    };
    let (mut clean, mut faulty) = (HistoryController::new(), HistoryController::new());
    for k in 0..5 {
        let want = clean.act(&hobs(k));
        let mut bad = hobs(k);
        bad[0] = f32::NAN;
        assert_eq!(faulty.try_act(&bad), Err(NonFinite { index: 0 }));
        let got = faulty.try_act(&hobs(k)).unwrap();
        assert_eq!(got.map(f32::to_bits), want.map(f32::to_bits));
    }
}

#[test]
fn generated_constants_match_the_export_report() {
    for (name, weight_bytes, ram, macs) in [
        (
            "mlp",
            fixture_mlp::WEIGHT_BYTES,
            fixture_mlp::RAM_BYTES,
            fixture_mlp::MACS,
        ),
        (
            "gru",
            fixture_gru::WEIGHT_BYTES,
            fixture_gru::RAM_BYTES,
            fixture_gru::MACS,
        ),
        (
            "history",
            fixture_history::WEIGHT_BYTES,
            fixture_history::RAM_BYTES,
            fixture_history::MACS,
        ),
    ] {
        let r = gpo_export::report::ExportReport::new(model(name)).unwrap();
        assert_eq!(
            (r.weight_bytes, r.ram_bytes, r.macs),
            (weight_bytes, ram, macs),
            "{name}"
        );
    }
    // The actuator limits are public at the crate root, as model.json has them.
    let Some((low, high)) = model("mlp").head.limits() else {
        panic!("the mlp fixture has a continuous head")
    };
    assert_eq!(
        (
            fixture_mlp::ACTION_LOW.to_vec(),
            fixture_mlp::ACTION_HIGH.to_vec()
        ),
        (low.to_vec(), high.to_vec())
    );
    assert_eq!(fixture_mlp::ACTION_LOW.len(), fixture_mlp::ACTION_DIM);
    // The history controller's window is its stated length.
    assert_eq!(
        (fixture_history::HISTORY, fixture_history::INPUT_DIM),
        (3, 3 * fixture_history::OBS_DIM)
    );
    // Hand count for the MLP: 8·64 + 64·64 + 64·2 MACs.
    assert_eq!(fixture_mlp::MACS, 8 * 64 + 64 * 64 + 64 * 2);
}
