//! Runs the bench groups a bench name selects, in table order, and collects their rows.

use crate::cli::{BenchName, Settings};
use crate::table::Row;

/// Runs `bench` (every group for `all`); `progress` is told each row id before it starts.
pub fn run(bench: BenchName, settings: &Settings, progress: &mut dyn FnMut(&str)) -> Vec<Row> {
    let mut rows = Vec::new();
    for group in bench.groups() {
        let mut part = match group {
            BenchName::Ipc => crate::ipc::run(settings, progress),
            BenchName::Delay => crate::delay::run(settings, progress),
            BenchName::Loop => crate::loops::run(settings, progress),
            BenchName::Kernels => crate::kernels::run(settings, progress),
            BenchName::E2e => crate::e2e::run(settings, progress),
            BenchName::Bridge => crate::bridge::run(settings, progress),
            BenchName::All => Vec::new(),
        };
        rows.append(&mut part);
    }
    rows
}
