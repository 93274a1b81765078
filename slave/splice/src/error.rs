//! The typed failures of a splice. Every variant names the stage and the values involved; the
//! think worker forwards them unchanged and the control loop keeps its current trajectory.

/// A boxed planner error carried as the source of a stage failure.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// `e` and its `source()` chain joined by `": "`, so a think rejection names the underlying
/// planner error (which leg, which solver failure), not only the splice stage.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut cur = e.source();
    while let Some(s) = cur {
        let text = s.to_string();
        // Many errors already print their source; do not repeat it.
        if !out.ends_with(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
        cur = s.source();
    }
    out
}

/// Why a splice produced no integrated trajectory.
#[derive(Debug, thiserror::Error)]
pub enum SpliceError {
    /// An argument is unusable (empty trajectory, zero sample counts, non-finite value, ...).
    #[error("invalid splice input: {what}")]
    InvalidInput {
        /// What is wrong, with the offending value.
        what: String,
    },
    /// No feasible temporary goal on the segment from the vehicle to the requested one.
    #[error(
        "no feasible temporary goal on the segment from ({from_x_m:.3}, {from_y_m:.3}) to \
         ({to_x_m:.3}, {to_y_m:.3}) (every point within R of an obstacle or out of bounds)"
    )]
    NoFeasibleTempGoal {
        /// Segment start (vehicle), x, m.
        from_x_m: f64,
        /// Segment start (vehicle), y, m.
        from_y_m: f64,
        /// Requested temporary goal, x, m.
        to_x_m: f64,
        /// Requested temporary goal, y, m.
        to_y_m: f64,
    },
    /// The original trajectory of a splice case (what the vehicle drives before t0) could not
    /// be planned.
    #[error("original trajectory of case {case} failed")]
    Original {
        /// Case id.
        case: u32,
        /// The planner's error.
        #[source]
        source: BoxError,
    },
    /// The intended trajectory could not be planned.
    #[error("intended trajectory from t0 = {t0_s:.4} s failed")]
    Intended {
        /// Event time, s.
        t0_s: f64,
        /// The planner's error.
        #[source]
        source: BoxError,
    },
    /// Every candidate connector failed to solve or collided.
    #[error(
        "all {total} candidate connectors rejected ({colliding} colliding, {failed} not solved); \
         keeping the current trajectory"
    )]
    AllCandidatesRejected {
        /// Candidates tried (N_orig x N_int).
        total: usize,
        /// Solved but colliding.
        colliding: usize,
        /// Solver failures.
        failed: usize,
    },
    /// A junction of the integrated trajectory jumps in the full state.
    #[error(
        "integrated trajectory jumps by {jump:.3e} in the full state at the {which} junction \
         (t = {t_s:.4} s, tolerance {tolerance:.1e})"
    )]
    Discontinuity {
        /// `"first"` (original -> connector) or `"second"` (connector -> intended).
        which: &'static str,
        /// Junction time on the integrated trajectory, s.
        t_s: f64,
        /// Largest absolute difference over `x, y, theta (wrapped), v, phi, a, omega`.
        jump: f64,
        /// Allowed jump.
        tolerance: f64,
    },
    /// The job was cancelled (superseded or past its deadline) while thinking.
    #[error("think cancelled at stage {stage}")]
    Cancelled {
        /// Stage that noticed the cancellation.
        stage: &'static str,
    },
}
