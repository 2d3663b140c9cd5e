//! Host inference time: the generated controller vs the interpreter on the same model, in one run.
//!
//! `cargo bench --bench inference` (criterion). The MLP fixture is the 2×64
//! tanh network (8 → 64 → 64 → 2, 4736 MACs); the GRU fixture is
//! 6 → 32 → GRU 16 → 3 (2544 MACs). Compare the two lines of each group: the
//! ratio is what this machine's noise cannot move much.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use gpo_export::interp::Interpreter;
use gpo_export::model::Model;
use gpo_runtime::Policy;

fn model(name: &str) -> Model {
    Model::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures/golden")
            .join(name)
            .join("model.json"),
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let obs_mlp = [0.3f32, -1.2, 0.8, 2.0, -0.4, 0.1, 1.5, -0.9];
    let mut g = c.benchmark_group("mlp_2x64_tanh");
    let mut ctrl = fixture_mlp::Controller::new();
    g.bench_function("generated", |b| b.iter(|| ctrl.act(black_box(&obs_mlp))));
    let mut interp = Interpreter::new(&model("mlp")).unwrap();
    g.bench_function("interpreter", |b| {
        b.iter(|| interp.act(black_box(&obs_mlp)).unwrap())
    });
    g.finish();

    let obs_gru = [0.3f32, -1.2, 0.8, 2.0, -0.4, 0.1];
    let mut g = c.benchmark_group("gru_16");
    let mut ctrl = fixture_gru::Controller::new();
    g.bench_function("generated", |b| b.iter(|| ctrl.act(black_box(&obs_gru))));
    let mut interp = Interpreter::new(&model("gru")).unwrap();
    g.bench_function("interpreter", |b| {
        b.iter(|| interp.act(black_box(&obs_gru)).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
