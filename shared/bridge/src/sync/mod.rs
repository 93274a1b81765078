//! Clock measurement between the two bridges, as pure functions and state machines (no I/O):
//!
//! - [`estimator`]: round trip and clock offset from echoed stamps, min-RTT filter, drift fit.
//! - [`window`]: a fixed-size window of recent values with percentiles (round trips, ages).
//! - [`echo`]: the latest peer stamp, shared from the receiving thread to the sending thread.

pub mod echo;
pub mod estimator;
pub mod window;
