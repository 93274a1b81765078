//! Human intention recognition (paper section 3, Algorithm 1, eqs. 2-14). Pure: no IPC,
//! recording, CLI or plotting (the HIR figures are drawn by the `report` crate).
//!
//! The operator's joystick force `F = [f1, f2]` (N) is the observation of a hidden intention: the
//! sector of the steering fan the operator wants the vehicle to head for. A Gaussian HMM with full
//! 2x2 covariances (eq. 2) is trained by Baum-Welch (eqs. 3-9) over several recorded sequences, the
//! number of states is chosen by BIC (eqs. 10-12), and the 50 Hz force stream is decoded online by
//! forward filtering and the Viterbi recursion (eqs. 13-14) with an intention-change detector.
//!
//! # Conventions
//! - `f1_n` is joystick axis 1 (longitudinal, pushing forward > 0), `f2_n` is axis 2 (steering,
//!   > 0 steers left).
//! - The *intention angle* of a force is `atan2(f2, f1)`: measured in the joystick plane from the f1
//!   axis toward f2, so positive angles are to the left. The intention fan spans +-40 degrees
//!   (paper Fig. 3a; [`sectors::DEFAULT_FAN_HALF_ANGLE_RAD`]).
//! - Hidden states are stored ordered by the angle of their mean force, so **state index = sector
//!   index**: 0 is the rightmost sector (most negative angle), `N-1` the leftmost. Each state carries
//!   its `sector_angle_rad` (angle of its mean, clamped into the fan), which the temporary goal uses
//!   relative to the vehicle heading.
//!
//! # Example
//!
//! Load the shipped model (or train one with [`train`]) and decode a force stream online, one
//! 50 Hz sample at a time: a steady push along one state's mean force commits that state's
//! sector after the detector's dwell.
//!
//! ```
//! use hir::{DecoderOptions, GaussianHmm, OnlineDecoder};
//!
//! let model = GaussianHmm::shipped().expect("the shipped model is valid");
//! let leftmost = model.n_states() - 1; // state index = sector index, 0 is the rightmost
//! let [f1_n, f2_n] = model.states()[leftmost].emission.mean_n();
//!
//! let mut decoder = OnlineDecoder::new(&model, DecoderOptions::default()).expect("valid");
//! let mut changes = Vec::new();
//! for _ in 0..10 {
//!     let step = decoder.step(f1_n, f2_n); // one sample, N; never allocates
//!     changes.extend(step.change);
//! }
//! assert_eq!(decoder.intention(), Some(leftmost));
//! assert_eq!(changes.len(), 1); // the first commitment, `from: None`
//! assert_eq!((changes[0].from, changes[0].to), (None, leftmost));
//! assert!(changes[0].sector_angle_rad > 0.0); // left of straight ahead
//!
//! // Letting go (below the deadband) carries no intention: nothing changes.
//! assert!(decoder.step(0.0, 0.0).change.is_none());
//! assert_eq!(decoder.intention(), Some(leftmost));
//! ```
//!
//! # Modules
//! - [`error`]: the [`HirError`] enum of this module.
//! - [`features`]: the one feature pipeline (raw force -> observation, push/no-push decision on
//!   the raw force) that training, offline decoding and the live session share.
//! - [`gaussian`]: the 2-D Gaussian emission density (eq. 2).
//! - [`hmm`]: the [`GaussianHmm`] parameters, validation and the scaled forward-backward pass.
//! - [`baum_welch`]: training (EM, eq. 8) with initialisation, restarts and convergence control.
//! - [`bic`]: the BIC sweep over the number of states (eqs. 10-12).
//! - [`sectors`]: fan geometry and the state-to-sector ordering.
//! - [`online`]: the allocation-free per-sample decoder and change detector.
//! - [`adapt`]: online adaptation of A and B while decoding (Algorithm 1), guarded, with rollback.
//! - [`metrics`]: the one set of metrics: state and committed-intention accuracy, latency from
//!   sector entry, false and missed changes, precision and recall.
//! - [`model_io`]: the model file (TOML or JSON).
//! - [`csv_io`]: force CSV files (`seq_id,t_s,f1_n,f2_n[,label]`) with line-numbered errors.
//!
//! The synthetic operator that generates labelled training data from the same sector model is
//! the `operator-model` crate's `generator`.

pub mod adapt;
pub mod baum_welch;
pub mod bic;
pub mod csv_io;
pub mod error;
pub mod features;
pub mod gaussian;
pub mod hmm;
pub mod metrics;
pub mod model_io;
pub mod online;
pub mod sectors;

pub use adapt::{AdaptOptions, AdaptStats};
pub use baum_welch::{train, TrainOptions, TrainResult};
pub use bic::{select_by_bic, BicRow, BicSelection};
pub use csv_io::LabelledSequence;
pub use error::HirError;
pub use features::{Feature, FeatureKind, FeatureOptions, FeaturePipeline};
pub use hmm::{GaussianHmm, HmmModel, HmmState};
pub use online::{
    DecodeStep, DecodedSequence, DecoderOptions, IntentionChange, OnlineDecoder, StartDistribution,
};
