//! Linear output properties, "the chosen action stays k", and VNNLIB queries: each method proves what it should, counterexamples are real, and unsat answers survive sampling.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use gpo_export::interp::Interpreter;
use gpo_export::model::{ActionHead, Model, Provenance};
use gpo_export::network::Layer;
use gpo_verify::bounds::attack::{margin, outputs};
use gpo_verify::bounds::query::{check, Answer, Case, Ineq, Query};
use gpo_verify::bounds::{vnnlib, Options};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn provenance() -> Provenance {
    Provenance {
        checkpoint_sha256: "0".repeat(64),
        task: "t".into(),
        algo: "a".into(),
        seed: 0,
        env_steps: 0,
    }
}

/// `y = (x0 + x1, x0 − x1)`, identity head.
fn sum_diff() -> Model {
    Model::new(
        provenance(),
        2,
        vec![Layer::Dense {
            weight: vec![vec![1.0, 1.0], vec![1.0, -1.0]],
            bias: vec![0.0, 0.0],
        }],
        ActionHead::Identity { outputs: 2 },
    )
}

fn only(methods: &[&str]) -> Options {
    Options::default()
        .select(&methods.iter().map(|s| s.to_string()).collect::<Vec<_>>())
        .unwrap()
}

fn unit_box() -> (Vec<f64>, Vec<f64>) {
    (vec![0.0, 0.0], vec![1.0, 1.0])
}

#[test]
fn a_linear_property_is_proved_by_each_method_that_can_and_refuted_where_false() {
    let m = sum_diff();
    let (lo, hi) = unit_box();
    // y0 − y1 = 2·x1 ∈ [0, 2]; interval arithmetic on y sees [−1, 3].
    let q = Query::all_hold(
        "diff".into(),
        lo.clone(),
        hi.clone(),
        &[(vec![1.0, -1.0], 2.5)],
    );
    let ans = |o: &Options| check(&m, &q, o).unwrap().answer;
    assert!(
        matches!(ans(&only(&["ibp"])), Answer::Unknown { .. }),
        "IBP alone cannot see the cancellation"
    );
    for (method, name) in [("crown", "crown"), ("lp", "lp"), ("bab", "bab")] {
        match ans(&only(&[method])) {
            Answer::Unsat { by } => assert_eq!(by, vec![name.to_string()], "{method}"),
            other => panic!("{method}: {other:?}"),
        }
    }
    // y0 + y1 = 2·x0 ≤ 1.9 fails at x0 = 1: a counterexample, from the attack or from branch and bound.
    let q = Query::all_hold("sum".into(), lo, hi, &[(vec![1.0, 1.0], 1.9)]);
    for methods in [vec!["attack"], vec!["bab", "attack"]] {
        match check(&m, &q, &only(&methods)).unwrap().answer {
            Answer::Sat { witness } => {
                let y = outputs(&mut Interpreter::new(&m).unwrap(), &witness.obs).unwrap();
                assert_eq!(y, witness.y);
                assert!(margin(&[1.0, 1.0], 1.9, &y) > 0.0, "{witness:?}");
            }
            other => panic!("{methods:?}: {other:?}"),
        }
    }
}

/// A random tanh MLP with `head`.
fn random_model(seed: u64, d: usize, a: usize, head: ActionHead) -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut dense = |o: usize, i: usize| Layer::Dense {
        weight: (0..o)
            .map(|_| (0..i).map(|_| rng.gen_range(-1.5f32..1.5)).collect())
            .collect(),
        bias: (0..o).map(|_| rng.gen_range(-0.3f32..0.3)).collect(),
    };
    let layers = vec![
        dense(8, d),
        Layer::Tanh,
        dense(8, 8),
        Layer::Relu,
        dense(a, 8),
    ];
    Model::new(provenance(), d, layers, head)
}

/// max and min of `c·y` over a grid of the box.
fn sampled_range(m: &Model, c: &[f64], lo: &[f64], hi: &[f64], n: usize) -> (f64, f64) {
    let mut it = Interpreter::new(m).unwrap();
    let (mut mn, mut mx) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..n {
        for j in 0..n {
            let t =
                |k: usize, s: usize| (lo[k] + (hi[k] - lo[k]) * s as f64 / (n - 1) as f64) as f32;
            let y = outputs(&mut it, &[t(0, i), t(1, j)]).unwrap();
            let v = margin(c, 0.0, &y);
            mn = mn.min(v);
            mx = mx.max(v);
        }
    }
    (mn, mx)
}

#[test]
fn linear_properties_on_squashed_and_clipped_actions_need_branch_and_bound() {
    for head in [
        ActionHead::TanhGaussianMean {
            low: vec![-1.0, -2.0],
            high: vec![1.0, 0.5],
        },
        ActionHead::GaussianMean {
            low: vec![-0.5, -0.5],
            high: vec![0.5, 0.5],
        },
    ] {
        let m = random_model(3, 2, 2, head.clone());
        let (lo, hi) = (vec![-1.0, -1.0], vec![1.0, 1.0]);
        let c = vec![1.0, -0.5];
        let (_, max) = sampled_range(&m, &c, &lo, &hi, 101);
        // Just above the sampled maximum: true (the grid is fine and the net smooth
        // enough that 2 % of headroom covers the gaps), and branch and bound proves it.
        let d = max + 0.02 * max.abs().max(0.1);
        let q = Query::all_hold("holds".into(), lo.clone(), hi.clone(), &[(c.clone(), d)]);
        let r = check(&m, &q, &Options::default()).unwrap();
        assert!(
            matches!(r.answer, Answer::Unsat { .. }),
            "{head:?} d={d}: {:?}",
            r.answer
        );
        // Below the sampled maximum: false, and the witness is real.
        let q = Query::all_hold(
            "fails".into(),
            lo,
            hi,
            &[(c.clone(), max - 0.05 * max.abs().max(0.1))],
        );
        match check(&m, &q, &Options::default()).unwrap().answer {
            Answer::Sat { witness } => {
                let y = outputs(&mut Interpreter::new(&m).unwrap(), &witness.obs).unwrap();
                assert!(margin(&c, max - 0.05 * max.abs().max(0.1), &y) > 0.0);
            }
            other => panic!("{head:?}: {other:?}"),
        }
    }
}

#[test]
fn the_chosen_action_stays_k_where_it_does_and_not_where_it_does_not() {
    // Logits (x0, x1, −x0 − x1 + 0.5): near (1, 0) the argmax is 0; over the unit box it is not.
    let m = Model::new(
        provenance(),
        2,
        vec![Layer::Dense {
            weight: vec![vec![1.0, 0.0], vec![0.0, 1.0], vec![-1.0, -1.0]],
            bias: vec![0.0, 0.0, 0.5],
        }],
        ActionHead::CategoricalArgmax { actions: 3 },
    );
    let q = Query::argmax_stays("stays 0".into(), vec![0.9, -0.1], vec![1.1, 0.1], 0, 3);
    let r = check(&m, &q, &Options::default()).unwrap();
    assert!(matches!(r.answer, Answer::Unsat { .. }), "{:?}", r.answer);
    let q = Query::argmax_stays("stays 0".into(), vec![0.0, 0.0], vec![1.0, 1.0], 0, 3);
    match check(&m, &q, &Options::default()).unwrap().answer {
        Answer::Sat { witness } => {
            let mut it = Interpreter::new(&m).unwrap();
            let a = it.act(&witness.obs).unwrap();
            assert_ne!(a, gpo_export::interp::Action::Discrete(0), "{witness:?}");
        }
        other => panic!("{other:?}"),
    }
    // A tie goes to the lowest index: at x = (0.5, 0.5) logits are (0.5, 0.5, −0.5), argmax 0,
    // so "stays 1" is broken there even though y1 ≥ y0.
    let q = Query::argmax_stays("stays 1".into(), vec![0.5, 0.5], vec![0.5, 0.5], 1, 3);
    assert!(matches!(
        check(&m, &q, &Options::default()).unwrap().answer,
        Answer::Sat { .. }
    ));
}

#[test]
fn recurrent_policies_are_queried_over_every_hidden_state() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let h = 4;
    let mut mat = |r: usize, c: usize| -> Vec<Vec<f32>> {
        (0..r)
            .map(|_| (0..c).map(|_| rng.gen_range(-0.5..0.5)).collect())
            .collect()
    };
    let m = Model::new(
        provenance(),
        2,
        vec![
            Layer::Gru {
                weight_ih: mat(3 * h, 2),
                weight_hh: mat(3 * h, h),
                bias_ih: vec![0.0; 3 * h],
                bias_hh: vec![0.0; 3 * h],
            },
            Layer::Dense {
                weight: mat(2, h),
                bias: vec![0.0, 0.0],
            },
        ],
        ActionHead::Identity { outputs: 2 },
    );
    // |y_i| ≤ Σ|w| since |h| ≤ 1: a bound that holds, and one just under the largest |y| found.
    let q = Query::all_hold(
        "bounded".into(),
        vec![-1.0; 2],
        vec![1.0; 2],
        &[(vec![1.0, 0.0], 2.1), (vec![-1.0, 0.0], 2.1)],
    );
    assert!(matches!(
        check(&m, &q, &Options::default()).unwrap().answer,
        Answer::Unsat { .. }
    ));
    let q = Query::all_hold(
        "tight".into(),
        vec![-1.0; 2],
        vec![1.0; 2],
        &[(vec![1.0, 0.0], 0.0)],
    );
    match check(&m, &q, &Options::default()).unwrap().answer {
        Answer::Sat { witness } => assert_eq!(witness.hidden.len(), 1),
        other => panic!("{other:?}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    /// An `unsat` answer is never contradicted by sampling the box through the runtime.
    #[test]
    fn unsat_answers_survive_sampling(seed in 0u64..1000, d in -1.0f64..1.0, tanh in any::<bool>()) {
        let head = if tanh {
            ActionHead::TanhGaussianMean { low: vec![-1.0; 2], high: vec![1.0; 2] }
        } else {
            ActionHead::Identity { outputs: 2 }
        };
        let m = random_model(seed, 2, 2, head);
        let c = vec![1.0, 1.0];
        let q = Query::all_hold("p".into(), vec![-0.5; 2], vec![0.5; 2], &[(c.clone(), d)]);
        let opts = Options { max_branches: 200, time_limit_s: 5.0, ..Options::default() };
        let r = check(&m, &q, &opts).unwrap();
        let (_, max) = sampled_range(&m, &c, &[-0.5, -0.5], &[0.5, 0.5], 41);
        match r.answer {
            Answer::Unsat { .. } => prop_assert!(max <= d, "unsat, but a sample gives {max} > {d}"),
            Answer::Sat { witness } => {
                let y = outputs(&mut Interpreter::new(&m).unwrap(), &witness.obs).unwrap();
                prop_assert!(margin(&c, d, &y) > 0.0);
            }
            Answer::Unknown { .. } => {}
        }
    }
}

const PROP: &str = "; an ACAS-Xu-style property with an input disjunction\n\
(declare-const X_0 Real)\n(declare-const X_1 Real)\n\
(declare-const Y_0 Real)\n(declare-const Y_1 Real)\n\
(assert (>= X_1 0.0))\n(assert (<= X_1 1.0))\n\
(assert (or (and (>= X_0 0.0) (<= X_0 0.5)) (and (>= X_0 0.5) (<= X_0 1.0))))\n\
(assert (or (and (>= (- Y_0 Y_1) 2.5)) (and (<= (+ Y_0 (* 2 Y_1)) -10))))\n";

#[test]
fn vnnlib_boxes_disjunctions_and_linear_outputs() {
    let m = sum_diff();
    let q = vnnlib::parse(PROP, Path::new("p.vnnlib"), &m, "p".into()).unwrap();
    // 2 input boxes × 2 output clauses.
    assert_eq!(q.cases.len(), 4);
    assert_eq!(q.cases[0].obs_low, vec![0.0, 0.0]);
    assert_eq!(q.cases[0].obs_high, vec![0.5, 1.0]);
    // Y_0 − Y_1 ≥ 2.5  ⟺  −Y_0 + Y_1 ≤ −2.5.
    assert_eq!(
        q.cases[0].clause,
        vec![Ineq {
            a: vec![-1.0, 1.0],
            b: -2.5,
            strict: false
        }]
    );
    assert_eq!(
        q.cases[1].clause,
        vec![Ineq {
            a: vec![1.0, 2.0],
            b: -10.0,
            strict: false
        }]
    );
    // y0 − y1 = 2·x1 ≤ 2 and y0 + 2·y1 = 3·x0 − x1 ≥ −1: unreachable.
    let r = check(&m, &q, &Options::default()).unwrap();
    assert!(matches!(r.answer, Answer::Unsat { .. }), "{:?}", r.answer);
    assert_eq!(vnnlib::result_text(&r.answer), "unsat\n");
    // Reachable once the threshold drops: sat, with VNN-COMP's counterexample.
    let sat = PROP.replace("2.5", "1.5");
    let q = vnnlib::parse(&sat, Path::new("p.vnnlib"), &m, "p".into()).unwrap();
    let r = check(&m, &q, &Options::default()).unwrap();
    let Answer::Sat { witness } = &r.answer else {
        panic!("{:?}", r.answer)
    };
    assert!(f64::from(witness.y[0] - witness.y[1]) >= 1.5);
    let text = vnnlib::result_text(&r.answer);
    assert!(
        text.starts_with("sat\n((X_0 ") && text.contains("(Y_1 "),
        "{text}"
    );
    // The spec.toml form reads back to the same query.
    let toml_text = vnnlib::to_spec_toml(&q, None);
    let dir = tempfile_dir();
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, toml_text).unwrap();
    let loaded = gpo_verify::bounds::spec::load(&spec, &m).unwrap();
    assert_eq!(loaded.queries[0].cases, q.cases);
}

fn tempfile_dir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("gpo-vnnlib-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn vnnlib_errors_name_the_line() {
    let m = sum_diff();
    let e = |text: &str| {
        vnnlib::parse(text, Path::new("p.vnnlib"), &m, "p".into())
            .unwrap_err()
            .to_string()
    };
    let decl = "(declare-const X_0 Real)\n(declare-const X_1 Real)\n(declare-const Y_0 Real)\n";
    let boxes =
        "(assert (>= X_0 0))\n(assert (<= X_0 1))\n(assert (>= X_1 0))\n(assert (<= X_1 1))\n";
    let msg = e(&format!("{decl}{boxes}(assert (<= Y_1 0))\n"));
    assert!(
        msg.contains("p.vnnlib: line 8") && msg.contains("Y_1 is used before"),
        "{msg}"
    );
    let msg = e("(declare-const X_2 Real)\n");
    assert!(
        msg.contains("line 1") && msg.contains("model has 2 observations"),
        "{msg}"
    );
    let msg = e(&format!("{decl}{boxes}(assert (<= (* Y_0 Y_0) 1))\n"));
    assert!(msg.contains("not linear"), "{msg}");
    let msg = e(&format!("{decl}{boxes}(assert (<= (+ X_0 X_1) 1))\n"));
    assert!(msg.contains("couples several inputs"), "{msg}");
    let msg = e(&format!(
        "{decl}(assert (>= X_0 0))\n(assert (<= X_0 1))\n(assert (>= X_1 0))\n"
    ));
    assert!(msg.contains("X_1 has no upper bound"), "{msg}");
    let msg = e(&format!("{decl}\n(assert (<= Y_0 1)"));
    assert!(
        msg.contains("line 5") && msg.contains("never closed"),
        "{msg}"
    );
    let msg = e(&format!("{decl}{boxes}(assert (xor (<= Y_0 1)))\n"));
    assert!(msg.contains("(xor …) is not supported"), "{msg}");
}

/// Hostile VNNLIB: nesting 20,000 deep used to overflow the stack (an
/// abort), and 10⁵ assertions took quadratic time (3·10⁴ took 16 s).
#[test]
fn vnnlib_nesting_is_bounded_and_many_assertions_parse() {
    let m = sum_diff();
    let decl = "(declare-const X_0 Real)\n(declare-const X_1 Real)\n(declare-const Y_0 Real)\n";
    let deep = format!(
        "{decl}(assert {}(<= Y_0 1){})\n",
        "(and ".repeat(20_000),
        ")".repeat(20_000)
    );
    let e = vnnlib::parse(&deep, Path::new("deep.vnnlib"), &m, "p".into())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("line 4") && e.contains("nest deeper than 256 levels"),
        "{e}"
    );
    let or_deep = deep.replace("(and ", "(or ");
    assert!(vnnlib::parse(&or_deep, Path::new("deep.vnnlib"), &m, "p".into()).is_err());
    // 10⁵ assertions, each one bound, all on one box: one case.
    let mut many = decl.to_string();
    for k in 0..100_000 {
        let x = k % 2;
        let v = 1.0 + (k / 2) as f64 * 1e-6;
        many.push_str(&format!(
            "(assert (<= X_{x} {v}))\n(assert (>= X_{x} -{v}))\n"
        ));
    }
    many.push_str("(assert (>= Y_0 5))\n");
    let q = vnnlib::parse(&many, Path::new("many.vnnlib"), &m, "p".into()).unwrap();
    assert_eq!(q.cases.len(), 1);
    assert_eq!(q.cases[0].obs_low, vec![-1.0, -1.0]);
    assert_eq!(q.cases[0].obs_high, vec![1.0, 1.0]);
    // A disjunction whose normal form explodes is refused by name, not built.
    let mut wide = decl.to_string();
    for _ in 0..20 {
        wide.push_str("(assert (or (<= Y_0 1) (>= Y_0 2)))\n");
    }
    let e = vnnlib::parse(&wide, Path::new("wide.vnnlib"), &m, "p".into())
        .unwrap_err()
        .to_string();
    assert!(e.contains("exceeds 100000 cases"), "{e}");
}

#[test]
fn cases_and_clauses_combine_as_a_disjunction() {
    // Two cases on disjoint boxes, only the second reachable.
    let m = sum_diff();
    let q = Query {
        name: "two".into(),
        cases: vec![
            Case {
                obs_low: vec![0.0, 0.0],
                obs_high: vec![0.5, 0.5],
                clause: vec![Ineq {
                    a: vec![-1.0, 0.0],
                    b: -1.5,
                    strict: false,
                }],
            },
            Case {
                obs_low: vec![0.5, 0.5],
                obs_high: vec![1.0, 1.0],
                clause: vec![
                    Ineq {
                        a: vec![-1.0, 0.0],
                        b: -1.5,
                        strict: false,
                    },
                    Ineq {
                        a: vec![0.0, 1.0],
                        b: 0.25,
                        strict: false,
                    },
                ],
            },
        ],
    };
    match check(&m, &q, &Options::default()).unwrap().answer {
        Answer::Sat { witness } => {
            assert_eq!(witness.case, 1);
            assert!(witness.y[0] >= 1.5 && witness.y[1] <= 0.25, "{witness:?}");
        }
        other => panic!("{other:?}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]
    /// Any text made of VNNLIB's tokens is an answer or an error, never a panic.
    #[test]
    fn vnnlib_parsing_never_panics(tokens in proptest::collection::vec(0usize..22, 0..60)) {
        const T: [&str; 22] = [
            "(", ")", "(", ")", "declare-const", "X_0", "X_1", "Y_0", "Y_1", "Y_9", "Real",
            "assert", "and", "or", "<=", ">=", "<", "=", "+", "-", "*", "0.5",
        ];
        let text: String = tokens.iter().map(|t| T[*t]).collect::<Vec<_>>().join(" ");
        let _ = vnnlib::parse(&text, Path::new("p.vnnlib"), &sum_diff(), "p".into());
    }
}

/// A clause whose rows are each reachable but not together: on the unit box
/// `y0 = x0 + x1 ≤ 0.5` needs both inputs small and `y1 = x0 − x1 ≥ 0.8`
/// (`−y1 ≤ −0.8`) needs `x0 ≥ 0.8`, so no point has both. Bounded one row at
/// a time the clause is never refuted; the joint LP refutes it at the root.
#[test]
fn a_conjunction_is_refuted_jointly_where_no_row_alone_is() {
    let m = sum_diff();
    let (lo, hi) = unit_box();
    let q = Query {
        name: "both".into(),
        cases: vec![Case {
            obs_low: lo,
            obs_high: hi,
            clause: vec![
                Ineq {
                    a: vec![1.0, 0.0],
                    b: 0.5,
                    strict: false,
                },
                Ineq {
                    a: vec![0.0, -1.0],
                    b: -0.8,
                    strict: false,
                },
            ],
        }],
    };
    // Without the LP (linear bounds only, no branch and bound) it stays unknown.
    let a = check(&m, &q, &only(&["ibp", "crown", "attack"]))
        .unwrap()
        .answer;
    assert!(matches!(a, Answer::Unknown { .. }), "{a:?}");
    // With it, unsat at the root, by the joint LP, and no branching.
    let r = check(&m, &q, &only(&["ibp", "crown", "lp", "attack"])).unwrap();
    match &r.answer {
        Answer::Unsat { by } => assert_eq!(by, &vec!["lp (rows jointly)".to_string()]),
        other => panic!("{other:?}"),
    }
    // Relax the second row until a point satisfies both: x = (0.5, 0) gives
    // y = (0.5, 0.5), so −y1 ≤ −0.5 is reachable together with y0 ≤ 0.5.
    let mut sat = q.clone();
    sat.cases[0].clause[1].b = -0.5;
    let a = check(&m, &sat, &Options::default()).unwrap().answer;
    assert!(matches!(a, Answer::Sat { .. }), "{a:?}");
}

/// A query that does not fit its model is a typed error naming the case and field, not a panic.
#[test]
fn a_mismatched_query_is_refused_before_any_work() {
    let m = sum_diff();
    let (lo, hi) = unit_box();
    let good = Case {
        obs_low: lo.clone(),
        obs_high: hi.clone(),
        clause: vec![Ineq {
            a: vec![1.0, 0.0],
            b: 0.5,
            strict: false,
        }],
    };
    let cases = [
        (
            Case {
                clause: vec![Ineq {
                    a: vec![1.0],
                    b: 0.5,
                    strict: false,
                }],
                ..good.clone()
            },
            "case[0].clause[0].a has 1 entries, expected 2",
        ),
        (
            Case {
                clause: vec![Ineq {
                    a: vec![1.0, f64::NAN],
                    b: 0.5,
                    strict: false,
                }],
                ..good.clone()
            },
            "case[0].clause[0] is NaN",
        ),
        (
            Case {
                obs_low: vec![0.0],
                ..good.clone()
            },
            "case[0].obs_low has 1 entries, expected 2",
        ),
        (
            Case {
                obs_high: vec![1.0, f64::INFINITY],
                ..good.clone()
            },
            "case[0].obs_high[1] is inf",
        ),
    ];
    for (c, want) in cases {
        let q = Query {
            name: "q".into(),
            cases: vec![c],
        };
        let e = check(&m, &q, &Options::default()).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains("property \"q\""), "{e}");
    }
}
