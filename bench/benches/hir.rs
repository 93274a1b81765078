//! Criterion kernels of the human intention recognition (hir):
//! - `hir/baum_welch_iteration_n8_12000`: one Baum-Welch iteration (E step over 8 sequences x 1500
//!   samples, parallel over sequences with rayon, then the M step) for an 8-state model;
//! - `hir/online_step_n8`: one 50 Hz sample through the online decoder (forward filter, online
//!   Viterbi, change detector) for an 8-state model;
//! - `hir/baseline_emissions_only_n8`: the same sample through the 8 Gaussian densities only (the
//!   floor of any per-sample update), as the in-run baseline of the online step.
//!
//! Run: `cargo bench --workspace --bench hir`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use hir::baum_welch::{em_iteration, TrainOptions};
use hir::online::{DecoderOptions, OnlineDecoder};
use operator_model::generator::{generate, true_model, GeneratorOptions};

fn bench_hir(c: &mut Criterion) {
    let options = GeneratorOptions::default();
    let data: Vec<Vec<[f64; 2]>> = generate(&options, 1)
        .expect("default generator options are valid")
        .into_iter()
        .map(|s| s.forces_n)
        .collect();
    assert_eq!(data.iter().map(Vec::len).sum::<usize>(), 12_000);
    let model = true_model(&options).expect("default generator options are valid");
    let train = TrainOptions::default();
    let mut group = c.benchmark_group("hir");
    group.bench_function("baum_welch_iteration_n8_12000", |b| {
        b.iter(|| em_iteration(black_box(&model), black_box(&data), &train).expect("valid data"))
    });
    let serial = TrainOptions {
        parallel: false,
        ..TrainOptions::default()
    };
    group.bench_function("baum_welch_iteration_n8_12000_serial", |b| {
        b.iter(|| em_iteration(black_box(&model), black_box(&data), &serial).expect("valid data"))
    });
    let mut decoder = OnlineDecoder::new(&model, DecoderOptions::default()).expect("valid options");
    let stream: Vec<[f64; 2]> = data.concat();
    let mut k = 0usize;
    group.bench_function("online_step_n8", |b| {
        b.iter(|| {
            let x = stream[k % stream.len()];
            k += 1;
            black_box(decoder.step(black_box(x[0]), black_box(x[1])))
        })
    });
    // Baseline measured in the same run: only the 8 emission densities and their exp, the floor
    // of any per-sample HMM update.
    let mut k2 = 0usize;
    group.bench_function("baseline_emissions_only_n8", |b| {
        b.iter(|| {
            let x = stream[k2 % stream.len()];
            k2 += 1;
            let mut acc = 0.0;
            for s in model.states() {
                acc += s.emission.log_pdf(black_box(x)).exp();
            }
            black_box(acc)
        })
    });
    group.finish();
}

criterion_group!(benches, bench_hir);
criterion_main!(benches);
