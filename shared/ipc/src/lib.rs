//! The inter-process shell of the master <-> slave link (not pure: iceoryx2 shared memory,
//! signals, the real-time scheduler).
//!
//! - [`node`]: iceoryx2 node with a run-specific prefix, zero-copy sender, delayed receiver
//!   (iceoryx2 samples held in a `shared::delay_line::DelayLine`), dead-node cleanup, and the
//!   SIGINT/SIGTERM stop flag (ctrlc) the binaries share.
//! - [`qos`]: the iceoryx2 quality of service both sides derive from `shared::link::LinkConfig`.
//! - [`wake`]: the wake-up event every sender notifies after a send, and the listener a reader
//!   that runs on data sleeps on.
//! - [`link_stats`]: the QoS of the two-host bridge's link statistics service and their reader.
//! - [`rt`]: the absolute-deadline loop schedule (skip-and-count) and SCHED_FIFO / mlockall.
//!
//! The message types, service names and the delay line itself are pure and live in `shared`.

pub mod link_stats;
pub mod node;
pub mod qos;
pub mod rt;
pub mod wake;
