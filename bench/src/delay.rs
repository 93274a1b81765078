//! The `delay` bench group: the DelayLine's accuracy, injected 0 / 10 / 100 / 500 ms against the
//! delay measured from the source stamp to the moment the sample is released.

use crate::cli::Settings;
use crate::table::{Baseline, Row};

const GROUP: &str = "delay";

/// The injected delays, ms.
pub const INJECTED_MS: [u64; 4] = [0, 10, 100, 500];

/// Runs the group and returns its rows.
pub fn run(_settings: &Settings, _progress: &mut dyn FnMut(&str)) -> Vec<Row> {
    INJECTED_MS
        .iter()
        .map(|&ms| {
            Row::not_built(
                &format!("delay.{ms}ms"),
                GROUP,
                format!("DelayLine injected {ms} ms: measured delay"),
                "shared::DelayLine (foundation)",
            )
            .baseline(Baseline::Constant {
                ns: ms * 1_000_000,
                label: "injected".into(),
            })
        })
        .collect()
}
