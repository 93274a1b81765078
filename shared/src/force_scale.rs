//! The one force scale of the joystick, shared by the admittance gains, the operator models, the
//! HMM training data and the intention recognition's deadband.
//!
//! **Full scale 20 N** per axis: the hand force at which the admittance law `v_r = k_F F` (eq. 1)
//! reaches the vehicle limits of Table 1 (3 m/s, 0.85 rad). The paper gives no value; 20 N is the
//! range of the sensors and devices a 2-DOF force joystick of this kind is built from (a
//! fingertip/hand force sensor of +-12..25 N full scale, e.g. ATI Nano17 SI-12 +-12 N or Nano25
//! SI-25 +-25 N; desktop haptic devices render 9-12 N continuously, Novint Falcon 9 N, Force
//! Dimension omega.3 12 N, so the operator pushes against cues of the same order) and a push a
//! hand holds for minutes without fatigue (pushes of 6-16 N, 30-80 % of full scale, are the
//! human-like operator's range, `operator_model::hand`).
//!
//! **Deadband 1 N** (5 % of full scale, the usual joystick deadband fraction of 5-10 %): a raw
//! force below it is a released stick and carries no intention. It sits above the sensor noise and
//! the resting hand (`operator_model::hand::ReleasedNoise`, about 0.3 N), but a brush of the hand
//! can cross it for a few samples.
//!
//! **Press threshold 3 N** (15 % of full scale): the push/no-push decision of the intention
//! recognition (`hir::features`) starts reading an intention only once the raw force reaches it,
//! and returns to "released" below the deadband (hysteresis), so a brush that crosses the
//! deadband is still no intention. A deliberate push (6 N and more) crosses it within its rise.

/// Full-scale hand force per axis, N: the admittance reaches the Table 1 limits here.
pub const FULL_SCALE_FORCE_N: f64 = 20.0;

/// Raw hand force below which the stick counts as released (no intention), N.
pub const DEADBAND_N: f64 = 1.0;

/// Raw hand force a push must reach before an intention is read, N (release: below
/// [`DEADBAND_N`]).
pub const PRESS_THRESHOLD_N: f64 = 3.0;

// The thresholds are ordered inside the full scale.
const _: () = assert!(0.0 < DEADBAND_N && DEADBAND_N < PRESS_THRESHOLD_N);
const _: () = assert!(PRESS_THRESHOLD_N < FULL_SCALE_FORCE_N);
