//! The frozen held-out human-like fixture (`models/fixtures/hir_human_heldout.csv`, made by
//! `slave hir generate --preset human --sequences 20 --samples 1500 --seed 9001` and committed
//! before any decoder setting was chosen; never tuned on) decoded by the shipped model with the
//! default decoder, exactly as `slave hir decode` does.
//!
//! The bounds are the measured levels (regression guards), not the targets of the intention
//! recognition (committed accuracy >= 97 %, p90 latency <= 150 ms, <= 0.5 false changes per
//! minute, < 2 % missed), which this decoder does not reach on the fixture yet (see
//! `slave/hir/README.md`).

use std::path::Path;

use hir::csv_io::read_force_csv;
use hir::metrics::{decode_and_evaluate, MetricOptions};
use hir::{DecoderOptions, GaussianHmm, OnlineDecoder};

#[test]
fn shipped_model_on_the_frozen_human_like_fixture() {
    let ws = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let model = GaussianHmm::load(ws.join("models/hir_default.toml")).unwrap();
    let data = read_force_csv(ws.join("models/fixtures/hir_human_heldout.csv")).unwrap();
    assert_eq!(data.len(), 20);
    let mut d = OnlineDecoder::new(&model, DecoderOptions::default()).unwrap();
    let sequences = data
        .iter()
        .map(|s| (s.labels.as_deref().unwrap_or(&[]), s.forces_n.as_slice()));
    let m = decode_and_evaluate(&mut d, sequences, &MetricOptions::default());
    assert_eq!(m.samples, 30_000);
    // Measured: 95.71 % settled, 4.04 % missed, p90 260 ms, 7.5 false changes per minute.
    assert!(m.committed_accuracy_settled >= 0.955, "{m:?}");
    assert!(m.missed_fraction() <= 0.045, "{m:?}");
    assert!(m.p90_latency_s.unwrap() <= 0.27, "{m:?}");
    assert!(m.false_changes_per_min <= 8.0, "{m:?}");
}
