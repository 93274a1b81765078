//! Subcommands of the `slave` binary. Each submodule owns one subcommand's arguments and runner.

pub mod hir;
pub mod hir_data;
pub mod plan;
pub mod plan_set;
pub mod report;
pub mod run;
pub mod splice;
