//! Errors of the intention-recognition module: every variant names what went wrong and where
//! (sequence and sample, file and line, model field).

use std::path::PathBuf;

/// Everything that can go wrong while training, loading, decoding or reading force data.
#[derive(Debug, thiserror::Error)]
pub enum HirError {
    /// No training data at all.
    #[error("no training sequences were given")]
    NoSequences,
    /// A training or decoding sequence has no samples.
    #[error("sequence {index} is empty")]
    EmptySequence {
        /// Position of the sequence in the input slice.
        index: usize,
    },
    /// A force sample is NaN or infinite.
    #[error(
        "sequence {sequence}, sample {sample}: force component {component} is not finite ({value})"
    )]
    NonFiniteSample {
        /// Position of the sequence in the input slice.
        sequence: usize,
        /// Sample index inside the sequence.
        sample: usize,
        /// 0 for f1, 1 for f2.
        component: usize,
        /// The offending value.
        value: f64,
    },
    /// Fewer samples than states: the model cannot be estimated.
    #[error("{samples} samples are too few to fit {n_states} states")]
    TooFewSamples {
        /// Total number of samples over all sequences.
        samples: usize,
        /// Requested number of states.
        n_states: usize,
    },
    /// The requested number of states is outside the supported range.
    #[error("number of states {n_states} is outside 1..={max}")]
    InvalidStateCount {
        /// Requested number of states.
        n_states: usize,
        /// Largest supported number of states.
        max: usize,
    },
    /// An option has a value that cannot work.
    #[error("option `{name}` = {value}: {reason}")]
    InvalidOption {
        /// Name of the option.
        name: &'static str,
        /// The offending value, printed.
        value: String,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// Model parameters are inconsistent (wrong sizes, not stochastic, not positive definite).
    #[error("invalid model: field `{field}`: {reason}")]
    InvalidModel {
        /// Dotted path of the field, e.g. `transitions[3]` or `states[2].covariance_n2`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error (part of the message, not a separate source).
        error: std::io::Error,
    },
    /// The model file could not be parsed.
    #[error("{path}: cannot parse model file: {reason}")]
    ModelParse {
        /// The file.
        path: PathBuf,
        /// Parser message (includes line and column when the parser knows them).
        reason: String,
    },
    /// The model could not be serialised.
    #[error("{path}: cannot serialise model: {reason}")]
    ModelSerialise {
        /// The file.
        path: PathBuf,
        /// Serialiser message.
        reason: String,
    },
    /// A figure could not be drawn or written.
    #[error("{path}: cannot draw figure: {reason}")]
    Figure {
        /// The output file.
        path: PathBuf,
        /// What the drawing backend reported.
        reason: String,
    },
    /// The model file has a validation problem.
    #[error("{path}: {error}")]
    ModelFile {
        /// The file.
        path: PathBuf,
        /// The validation error (part of the message, not a separate source).
        error: Box<HirError>,
    },
    /// A CSV file has a bad header or row.
    #[error("{path}:{line}: {reason}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number (1 = header).
        line: u64,
        /// What is wrong on that line.
        reason: String,
    },
}
