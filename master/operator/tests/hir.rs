//! Intention-recognition tests that need generated operator data. The synthetic operator is
//! this crate's `generator`; `hir` cannot depend on it, so the tests of `hir` that train on or
//! decode generated sequences live here, one module per `hir` module.

mod baum_welch {
    //! Baum-Welch training on generated data: recovery of the generating model, monotone
    //! likelihood, deterministic restarts, robustness to force spikes.

    use hir::baum_welch::*;
    use operator_model::generator::{generate, true_model, GeneratorOptions};

    fn data(n_sequences: usize, samples: usize, seed: u64) -> Vec<Vec<[f64; 2]>> {
        let o = GeneratorOptions {
            n_sequences,
            samples_per_sequence: samples,
            ..Default::default()
        };
        generate(&o, seed)
            .unwrap()
            .into_iter()
            .map(|s| s.forces_n)
            .collect()
    }
    #[test]
    fn recovers_the_generating_8_state_model() {
        let truth = true_model(&GeneratorOptions::default()).unwrap();
        let seqs = data(8, 1500, 11);
        let r = train(
            &seqs,
            8,
            &TrainOptions {
                restarts: 2,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(r.converged, "{} iterations", r.iterations);
        let m = &r.model;
        for k in 0..8 {
            let (a, b) = (
                m.states()[k].emission.mean_n(),
                truth.states()[k].emission.mean_n(),
            );
            let err = (a[0] - b[0]).hypot(a[1] - b[1]);
            assert!(err < 0.1, "state {k}: mean {a:?} vs {b:?} ({err} N)");
            for j in 0..8 {
                let d = (m.transition(k, j) - truth.transition(k, j)).abs();
                assert!(
                    d < 0.02,
                    "A[{k}][{j}] = {} vs {}",
                    m.transition(k, j),
                    truth.transition(k, j)
                );
            }
        }
        // Truth likelihood is not higher than the fitted one by more than noise.
        let ll_truth: f64 = seqs.iter().map(|s| truth.log_likelihood(s).unwrap()).sum();
        assert!(
            r.log_likelihood >= ll_truth - 1.0,
            "{} vs truth {ll_truth}",
            r.log_likelihood
        );
        let info = m.training().unwrap();
        assert_eq!((info.n_samples, info.n_sequences), (12_000, 8));
    }
    #[test]
    fn log_likelihood_never_decreases_across_iterations() {
        let seqs = data(4, 600, 2);
        for (n, restarts) in [(3, 2), (8, 2), (10, 1)] {
            let r = train(
                &seqs,
                n,
                &TrainOptions {
                    restarts,
                    tolerance: 0.0,
                    max_iterations: 40,
                    ..Default::default()
                },
            )
            .unwrap();
            let h = &r.log_likelihood_history;
            assert_eq!(h.len(), 41);
            for w in h.windows(2) {
                assert!(
                    w[1] >= w[0] - 1e-8 * w[0].abs(),
                    "N = {n}: {} then {}",
                    w[0],
                    w[1]
                );
            }
            assert!(h[40] > h[0], "N = {n}: training improved nothing");
        }
    }
    #[test]
    fn restarts_are_deterministic_for_a_seed() {
        let seqs = data(2, 400, 9);
        let o = TrainOptions {
            restarts: 3,
            seed: 5,
            max_iterations: 30,
            ..Default::default()
        };
        let a = train(&seqs, 5, &o).unwrap();
        let b = train(
            &seqs,
            5,
            &TrainOptions {
                parallel: false,
                ..o.clone()
            },
        )
        .unwrap();
        assert_eq!(a.model, b.model);
        assert_eq!(a.restart_log_likelihoods, b.restart_log_likelihoods);
        assert_eq!(a.restart_log_likelihoods.len(), 3);
        let best = a
            .restart_log_likelihoods
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(a.log_likelihood, best);
    }
    #[test]
    fn a_40_newton_spike_breaks_neither_training_nor_the_model() {
        let mut seqs = data(4, 1000, 4);
        seqs[1][500] = [40.0, 0.0];
        seqs[2][10] = [0.0, -40.0];
        let r = train(
            &seqs,
            8,
            &TrainOptions {
                restarts: 3,
                seed: 1,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(r.log_likelihood.is_finite());
        let truth = true_model(&GeneratorOptions::default()).unwrap();
        for k in 0..8 {
            let (a, b) = (
                r.model.states()[k].emission.mean_n(),
                truth.states()[k].emission.mean_n(),
            );
            assert!(
                (a[0] - b[0]).hypot(a[1] - b[1]) < 0.25,
                "state {k}: {a:?} vs {b:?}"
            );
        }
    }
}

mod bic {
    //! The BIC sweep picks the number of sectors the data was generated with.

    use hir::baum_welch::TrainOptions;
    use hir::bic::*;
    use operator_model::generator::{generate, GeneratorOptions};

    #[test]
    fn bic_picks_8_states_on_8_sector_data() {
        let o = GeneratorOptions {
            n_sequences: 8,
            samples_per_sequence: 1000,
            ..Default::default()
        };
        let seqs: Vec<Vec<[f64; 2]>> = generate(&o, 21)
            .unwrap()
            .into_iter()
            .map(|s| s.forces_n)
            .collect();
        let mut calls = 0;
        let sel = select_by_bic(
            &seqs,
            6..=10,
            &TrainOptions {
                restarts: 2,
                ..Default::default()
            },
            &mut |_, _| calls += 1,
        )
        .unwrap();
        let table: Vec<(usize, f64)> = sel.rows.iter().map(|r| (r.n_states, r.bic)).collect();
        assert_eq!(sel.best_n_states, 8, "{table:?}");
        assert_eq!(sel.rows.len(), 5);
        assert_eq!(calls, 10);
        assert_eq!(sel.best.model.n_states(), 8);
    }
}

mod csv_io {
    //! Generated data round-trips through a force CSV file.

    use hir::csv_io::*;
    use operator_model::generator::{generate, GeneratorOptions};

    #[test]
    fn generated_data_round_trips_through_a_file() {
        let o = GeneratorOptions {
            n_sequences: 3,
            samples_per_sequence: 50,
            ..Default::default()
        };
        let seqs = generate(&o, 5).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.csv");
        write_force_csv(&p, &seqs).unwrap();
        let back = read_force_csv(&p).unwrap();
        assert_eq!(back.len(), 3);
        for (a, b) in seqs.iter().zip(&back) {
            assert_eq!(a.seq_id, b.seq_id);
            assert_eq!(Some(&a.labels), b.labels.as_ref());
            for (x, y) in a.forces_n.iter().zip(&b.forces_n) {
                assert!((x[0] - y[0]).abs() < 1e-6 && (x[1] - y[1]).abs() < 1e-6);
            }
        }
        assert_eq!(back[1].first_line, 52);
    }
}

mod model_io {
    //! The model file (TOML, JSON) round-trips the generating model exactly; bad files name the
    //! file and field.

    use hir::hmm::TrainingInfo;
    use hir::model_io::*;
    use hir::{GaussianHmm, HirError};
    use operator_model::generator::{true_model, GeneratorOptions};

    fn model() -> GaussianHmm {
        true_model(&GeneratorOptions::default())
            .unwrap()
            .with_training(TrainingInfo {
                log_likelihood: -1234.5,
                n_samples: 100,
                n_sequences: 2,
                iterations: 7,
                converged: true,
            })
    }

    #[test]
    fn toml_and_json_round_trip_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let m = model();
        for name in ["m.toml", "m.json"] {
            let p = dir.path().join(name);
            m.save_with_comment(&p, Some("made by a test\nsecond line"))
                .unwrap();
            let back = GaussianHmm::load(&p).unwrap();
            assert_eq!(back, m, "{name}");
        }
        let text = std::fs::read_to_string(dir.path().join("m.toml")).unwrap();
        assert!(
            text.starts_with("# made by a test\n# second line\n"),
            "{text}"
        );
    }

    #[test]
    fn bad_files_name_the_file_and_field() {
        let dir = tempfile::tempdir().unwrap();
        let good = model().to_model_text(false, None).unwrap();
        let p = dir.path().join("bad.toml");
        // Row of A that does not sum to one.
        let broken = good.replacen("transitions = [[0.99,", "transitions = [[0.5,", 1);
        assert_ne!(broken, good, "the replacement must hit");
        std::fs::write(&p, &broken).unwrap();
        let e = GaussianHmm::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("bad.toml") && e.contains("transitions[0]"),
            "{e}"
        );
        // Syntax error.
        std::fs::write(&p, "format = \n").unwrap();
        let e = GaussianHmm::load(&p).unwrap_err();
        assert!(matches!(e, HirError::ModelParse { .. }), "{e}");
        // Wrong format tag.
        std::fs::write(&p, good.replace(MODEL_FORMAT, "other/2")).unwrap();
        assert!(GaussianHmm::load(&p)
            .unwrap_err()
            .to_string()
            .contains("format"));
        // Missing file.
        assert!(matches!(
            GaussianHmm::load(dir.path().join("none.toml")),
            Err(HirError::Io { .. })
        ));
    }
}

mod online {
    //! Online decoding of generated data: agreement with batch Viterbi, change detection,
    //! robustness, and the shipped model against the accuracy and latency targets.

    use hir::online::*;
    use operator_model::generator::{generate, true_model, GeneratorOptions};

    fn decoder() -> OnlineDecoder {
        OnlineDecoder::new(
            &true_model(&GeneratorOptions::default()).unwrap(),
            DecoderOptions::default(),
        )
        .unwrap()
    }
    #[test]
    fn online_viterbi_end_state_matches_batch_viterbi_at_every_sample() {
        let model = true_model(&GeneratorOptions::default()).unwrap();
        let o = GeneratorOptions {
            n_sequences: 1,
            samples_per_sequence: 300,
            ..Default::default()
        };
        let seq = &generate(&o, 3).unwrap()[0];
        let features = hir::FeatureOptions {
            deadband_n: 0.0,
            press_n: 0.0,
            ..hir::FeatureOptions::raw()
        };
        let mut d =
            OnlineDecoder::with_features(&model, DecoderOptions::default(), features).unwrap();
        for (t, x) in seq.forces_n.iter().enumerate() {
            let step = d.step(x[0], x[1]);
            let (batch, _) = model.viterbi(&seq.forces_n[..=t]).unwrap();
            assert_eq!(step.state, *batch.last().unwrap(), "t = {t}");
            let s: f64 = d.posterior().iter().sum();
            assert!((s - 1.0).abs() < 1e-9);
        }
    }
    #[test]
    fn a_jump_between_sectors_fires_exactly_one_change_quickly() {
        let mut d = decoder();
        let model = d.model().clone();
        let m2 = model.states()[2].emission.mean_n();
        let m5 = model.states()[5].emission.mean_n();
        let mut events = Vec::new();
        for t in 0..200 {
            let x = if t < 100 { m2 } else { m5 };
            if let Some(c) = d.step(x[0], x[1]).change {
                events.push(c);
            }
        }
        assert_eq!(events.len(), 2, "{events:?}");
        assert_eq!(events[0].from, None);
        assert_eq!(events[0].to, 2);
        assert_eq!(events[1].from, Some(2));
        assert_eq!(events[1].to, 5);
        assert!(
            events[1].sample >= 100 && events[1].sample <= 108,
            "{:?}",
            events[1]
        );
        assert!((events[1].sector_angle_rad - model.sector_angle_rad(5).unwrap()).abs() < 1e-12);
        assert_eq!(d.intention(), Some(5));
    }
    #[test]
    fn deadband_spike_and_nan_do_not_trigger_changes() {
        let mut d = decoder();
        let m3 = d.model().states()[3].emission.mean_n();
        let mut changes = Vec::new();
        for t in 0..300 {
            let x = match t {
                100 => [40.0, 30.0],      // 40 N-class spike, one sample
                150 => [f64::NAN, 0.0],   // sensor glitch
                200..=240 => [0.3, -0.2], // released joystick, inside deadband
                _ => m3,
            };
            let s = d.step(x[0], x[1]);
            assert!(s.posterior.is_finite() && s.sector_angle_rad.is_finite());
            assert!(d.posterior().iter().all(|p| p.is_finite()));
            if (200..=240).contains(&t) || t == 150 {
                assert!(!s.observed);
            }
            if (200..=240).contains(&t) {
                // A released stick is no intention: the release clears the committed one.
                assert_eq!(s.intention, None, "t = {t}");
            }
            if let Some(c) = s.change {
                changes.push((t, c.from, c.to));
            }
        }
        // The spike and the glitch change nothing: the initial commitment, and the commitment
        // of the push after the release (from no intention), both to sector 3.
        assert_eq!(changes.len(), 2, "{changes:?}");
        assert!(changes[0].0 < 100 && changes[0].1.is_none() && changes[0].2 == 3);
        assert!(changes[1].0 > 240 && changes[1].1.is_none() && changes[1].2 == 3);
        assert_eq!(d.intention(), Some(3));
        d.reset();
        assert_eq!(d.intention(), None);
    }
    #[test]
    fn jump_preset_keeps_its_numbers_on_held_out_data() {
        use hir::metrics::{decode_and_evaluate, MetricOptions};
        // The generating model of the jump preset, raw features: the model-class reference.
        let model = true_model(&GeneratorOptions::default()).unwrap();
        let o = GeneratorOptions::default();
        let data = generate(&o, 1002).unwrap();
        // The jump preset's detector setting (3 samples of dwell).
        let options = DecoderOptions {
            dwell_samples: 3,
            ..Default::default()
        };
        let mut d = OnlineDecoder::new(&model, options).unwrap();
        let sequences = data
            .iter()
            .map(|s| (s.labels.as_slice(), s.forces_n.as_slice()));
        let m = decode_and_evaluate(&mut d, sequences, &MetricOptions::default());
        assert!(m.state_accuracy >= 0.97, "{m:?}");
        assert!(m.p90_latency_s.unwrap() <= 0.12, "{m:?}");
        assert!(m.false_changes_per_min <= 0.5, "{m:?}");
        assert!(m.detected as f64 >= 0.95 * m.true_changes as f64, "{m:?}");
    }
    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        #[test]
        fn any_input_stream_keeps_the_decoder_finite(
            xs in proptest::collection::vec(
                (proptest::prelude::any::<f64>(), -1e7f64..1e7, proptest::prelude::any::<bool>()), 1..200)
        ) {
            let mut d = decoder();
            for (a, b, swap) in xs {
                let (f1, f2) = if swap { (b, a) } else { (a, b) };
                let s = d.step(f1, f2);
                proptest::prop_assert!(s.posterior.is_finite() && s.sector_angle_rad.is_finite());
                let sum: f64 = d.posterior().iter().sum();
                proptest::prop_assert!((sum - 1.0).abs() < 1e-9, "posterior sums to {}", sum);
                proptest::prop_assert!(s.state < 8);
            }
        }
    }
    #[test]
    fn invalid_options_are_rejected() {
        let m = true_model(&GeneratorOptions::default()).unwrap();
        for o in [
            DecoderOptions {
                enter_posterior: 0.0,
                ..Default::default()
            },
            DecoderOptions {
                exit_posterior: 0.95,
                ..Default::default()
            },
            DecoderOptions {
                dwell_samples: 0,
                ..Default::default()
            },
            DecoderOptions {
                max_turn_rate_rad_per_s: f64::NAN,
                ..Default::default()
            },
        ] {
            assert!(OnlineDecoder::new(&m, o).is_err());
        }
    }
}

mod adaptation {
    //! Online adaptation (Algorithm 1's updates of A and B, `hir::adapt`): a model trained on
    //! the human-like preset follows an operator whose pushes are biased by 3 degrees and wobble
    //! more (what the magnitude-invariant direction feature cannot absorb), and does not harm an
    //! operator the model already fits. Seeds 7001.. are used here only.

    use hir::metrics::{decode_and_evaluate, DecodeMetrics, MetricOptions};
    use hir::{AdaptOptions, DecoderOptions, GaussianHmm, LabelledSequence, OnlineDecoder};
    use operator_model::generator::{generate_human, HumanOptions};
    use operator_model::hand::HandParams;

    fn preset(shifted: bool, n_sequences: usize, seed: u64) -> Vec<LabelledSequence> {
        let hand = if shifted {
            HandParams {
                direction_bias_rad: 3f64.to_radians(),
                angle_noise_rad: 2.5f64.to_radians(),
                ..HandParams::default()
            }
        } else {
            HandParams::default()
        };
        let o = HumanOptions {
            n_sequences,
            samples_per_sequence: 1500,
            hand,
            ..Default::default()
        };
        generate_human(&o, seed).unwrap()
    }

    /// Decodes `data` in order with one decoder (adaptation carries over between sequences) and
    /// scores it; returns the metrics and the model as the decoder left it.
    fn decode(
        model: &GaussianHmm,
        adaptation: Option<AdaptOptions>,
        data: &[LabelledSequence],
    ) -> (DecodeMetrics, GaussianHmm) {
        let mut d = OnlineDecoder::new(
            model,
            DecoderOptions {
                adaptation,
                ..Default::default()
            },
        )
        .unwrap();
        let sequences = data
            .iter()
            .map(|s| (s.labels.as_slice(), s.forces_n.as_slice()));
        (
            decode_and_evaluate(&mut d, sequences, &MetricOptions::default()),
            d.model().clone(),
        )
    }

    /// Measured (this test's seeds): on the held-out shifted operator the trained model scores
    /// 83.2 % settled committed accuracy; frozen after 240 / 480 s of adaptation on other shifted
    /// data, 87.3 / 88.7 % (a model trained on shifted data: 94 %). On the original operator,
    /// decoding with adaptation on scores 96.4 % against 95.8 % without (8.6 false changes per
    /// minute either way); after the 480 s on the shifted operator, adapting on the original
    /// operator again recovers 93.1 % from the 90.7 % of the shifted model frozen.
    #[test]
    fn a_shifted_operator_is_learned_and_the_original_one_is_not_harmed() {
        let trained = GaussianHmm::shipped().unwrap();
        let on = Some(AdaptOptions::default());
        let shifted_test = preset(true, 10, 7001);
        let original_test = preset(false, 10, 7002);
        let (before, _) = decode(&trained, None, &shifted_test);
        let (_, adapted_240) = decode(&trained, on, &preset(true, 8, 7003));
        let (_, adapted_480) = decode(&trained, on, &preset(true, 16, 7003));
        let (after_240, _) = decode(&adapted_240, None, &shifted_test);
        let (after_480, _) = decode(&adapted_480, None, &shifted_test);
        let (plain, _) = decode(&trained, None, &original_test);
        let (adapting, _) = decode(&trained, on, &original_test);
        let (frozen_back, _) = decode(&adapted_480, None, &original_test);
        let (back, _) = decode(&adapted_480, on, &original_test);
        let acc = |m: &DecodeMetrics| m.committed_accuracy_settled;
        let report = format!(
            "shifted: trained {:.4}, adapted 240 s {:.4}, 480 s {:.4}\n\
             original: trained {:.4} ({:.1}/min), adapting {:.4} ({:.1}/min), \
             480 s shifted model frozen {:.4}, back (adapting) {:.4}",
            acc(&before),
            acc(&after_240),
            acc(&after_480),
            acc(&plain),
            plain.false_changes_per_min,
            acc(&adapting),
            adapting.false_changes_per_min,
            acc(&frozen_back),
            acc(&back),
        );
        println!("{report}");
        assert!(acc(&after_240) >= acc(&before) + 0.03, "{report}");
        assert!(acc(&after_480) >= acc(&before) + 0.05, "{report}");
        assert!(acc(&after_480) > acc(&after_240), "{report}");
        // Adapting never costs the operator the model fits more than half a point, nor more
        // than 1.5 false changes per minute.
        assert!(acc(&adapting) >= acc(&plain) - 0.005, "{report}");
        assert!(
            adapting.false_changes_per_min <= plain.false_changes_per_min + 1.5,
            "{report}"
        );
        // Back on the original operator, adapting recovers what the frozen shifted model lost.
        assert!(acc(&back) > acc(&frozen_back), "{report}");
        // Deterministic.
        let (_, again) = decode(&trained, on, &preset(true, 8, 7003));
        assert_eq!(again, adapted_240);
    }
}
