//! The vehicle side of the teleoperation stack.
//!
//! - [`sim`]: the lockstep simulation of master, link and slave on a simulated clock.
//! - [`deployed`]: the wired session inside the `slave` process (think worker, recorder).
//! - [`cli`]: the subcommands of the `slave` binary.

pub mod cli;
pub mod deployed;
pub mod sim;
