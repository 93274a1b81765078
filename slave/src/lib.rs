//! The vehicle side of the teleoperation stack.
//!
//! - [`session`]: the fully wired slave step (HIR, temporary goal, think, adoption, tracking).
//! - [`sim`]: the lockstep simulation of master, link and slave on a simulated clock.
//! - [`report`]: recording -> paper figures (SVG/PNG) and run summary.
//! - [`deployed`]: the wired session inside the `slave` process (think worker, recorder).
//! - [`cli`]: the subcommands of the `slave` binary.
//! - [`control_loop`]: the slave's per-cycle step function (pure; binary and simulation).

pub mod cli;
pub mod control_loop;
pub mod deployed;
pub mod report;
pub mod session;
pub mod sim;
