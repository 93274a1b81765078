//! The `delay` bench group: the DelayLine's accuracy, injected 0 / 10 / 100 / 500 ms against the
//! delay measured from the source stamp to the moment the sample is released.

use crate::cli::Settings;
use crate::project_link::delay_accuracy;
use crate::stats::format_ns;
use crate::table::{Baseline, Outcome, Row};

const GROUP: &str = "delay";

/// The injected delays, ms.
pub const INJECTED_MS: [u64; 4] = [0, 10, 100, 500];

/// Runs the group and returns its rows.
pub fn run(settings: &Settings, progress: &mut dyn FnMut(&str)) -> Vec<Row> {
    INJECTED_MS
        .iter()
        .map(|&ms| {
            let id = format!("delay.{ms}ms");
            progress(&id);
            let name = format!("DelayLine injected {ms} ms: measured delay");
            let row = match delay_accuracy(ms as f64, settings.delay_duration_s) {
                Ok(run) => {
                    let note = format!(
                        "{} sent, {} delivered, {} lost; 50 Hz stream, drained every {} and at release times (as the slave){}",
                        run.sent,
                        run.delivered,
                        run.lost,
                        format_ns(run.poll_period_ns),
                        run.measured
                            .map(|m| format!(
                                "; error p50 {}, max {}",
                                format_ns(m.p50_ns.saturating_sub(ms * 1_000_000)),
                                format_ns(m.max_ns.saturating_sub(ms * 1_000_000))
                            ))
                            .unwrap_or_default()
                    );
                    match run.measured {
                        Some(m) => Row::measured(&id, GROUP, name, m).note(note),
                        None => Row::with_outcome(
                            &id,
                            GROUP,
                            name,
                            Outcome::Failed("nothing delivered".into()),
                        )
                        .note(note),
                    }
                }
                Err(e) => Row::with_outcome(&id, GROUP, name, Outcome::Failed(e.to_string())),
            };
            row.baseline(Baseline::Constant {
                ns: ms * 1_000_000,
                label: "injected".into(),
            })
        })
        .collect()
}
