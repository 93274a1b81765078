//! Models of the human operator (pure: no IPC, threads, recording or CLI; seeded, deterministic).
//!
//! - [`operator`]: the scripted operator of the paper's three cases, a closed-loop
//!   `ForceSource` that watches the (delayed) vehicle state and pushes the joystick.
//! - [`generator`]: the synthetic 8-sector operator that generates labelled force sequences
//!   (the HMM's training and held-out data) and the Gaussian HMM it samples from.
//!
//! - [`hand`]: the human-like hand force model both of them use.
//!
//! Both follow the sector model of the intention recognition (`hir`).

pub mod generator;
pub mod hand;
pub mod operator;
