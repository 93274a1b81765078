//! Latency benches of the teleoperation stack. Every figure is a distribution (p50, p99,
//! p99.9, max from an hdrhistogram) and, wherever a baseline exists, a ratio against that
//! baseline measured in the same run, because the machines are shared and noisy. Not pure: it
//! starts the project's binaries as processes, opens iceoryx2 services, sets SCHED_FIFO, runs
//! `cyclictest` and the Python IPOPT reference; only [`table`], [`stats`] and the analysis in
//! [`splice_e2e`] are plain functions over data.
//!
//! - [`cli`]: options, validation and run settings.
//! - [`stats`]: the hdrhistogram recorder and summaries.
//! - [`table`]: rows, ratios, text and Markdown rendering.
//! - [`clock`], [`rt`]: absolute sleeps, SCHED_FIFO.
//! - [`machine`]: what the run was measured on.
//! - [`ipc_bare`], [`sleep_loop`], [`cyclictest`]: the baselines.
//! - [`procs`], [`master_loop`]: the project's binaries as real processes.
//! - [`project_link`]: round trip and DelayLine accuracy over the project's own link.
//! - [`ipc`], [`delay`], [`loops`], [`kernels`], [`e2e`], [`bridge`]: the bench groups
//!   ([`splice_e2e`]: the intention -> splice row of `e2e`; [`bridge`]: the two-host link).
//! - [`ipopt`]: the CasADi/IPOPT reference of the `kernels` rows (Python venv, same run).
//! - [`think_corpus`]: the think-job corpus (record, replay, the per-kind `kernels` rows).
//! - [`suite`]: runs the groups a bench name selects.

pub mod bridge;
pub mod cli;
pub mod clock;
pub mod cyclictest;
pub mod delay;
pub mod e2e;
pub mod ipc;
pub mod ipc_bare;
pub mod ipopt;
pub mod kernels;
pub mod loops;
pub mod machine;
pub mod master_loop;
pub mod procs;
pub mod project_link;
pub mod rt;
pub mod sleep_loop;
pub mod splice_e2e;
pub mod stats;
pub mod suite;
pub mod table;
pub mod think_corpus;
