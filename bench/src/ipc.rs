//! The `ipc` bench group: the round trip master -> slave -> master through the project's own
//! services and message types (zero injected delay) against the bare iceoryx2 ping-pong of the
//! same payload sizes, each busy-polling and event-driven, all in the same run.

use crate::cli::Settings;
use crate::ipc_bare::{ping_pong, Wake};
use crate::table::{Outcome, Row};

/// Words (u64) of the outbound payload (the operator command).
pub const OUT_WORDS: usize = 8;
/// Words (u64) of the return payload (the vehicle state).
pub const BACK_WORDS: usize = 16;

const GROUP: &str = "ipc";

/// Runs the group and returns its rows.
pub fn run(settings: &Settings, progress: &mut dyn FnMut(&str)) -> Vec<Row> {
    let mut rows = Vec::new();
    for wake in [Wake::BusyPoll, Wake::Event] {
        let id = format!("ipc.bare.{}", wake.id());
        progress(&id);
        let name = format!(
            "bare iceoryx2 ping-pong {} B / {} B, {}",
            8 * OUT_WORDS,
            8 * BACK_WORDS,
            wake.label()
        );
        let row = match ping_pong::<OUT_WORDS, BACK_WORDS>(
            settings.ipc_round_trips,
            settings.ipc_warmup,
            wake,
        ) {
            Ok(s) => Row::measured(&id, GROUP, name, s),
            Err(e) => Row::with_outcome(&id, GROUP, name, Outcome::Failed(e.to_string())),
        };
        rows.push(
            row.as_baseline()
                .note("two threads, one ipc node each; round trip"),
        );
    }
    for wake in [Wake::BusyPoll, Wake::Event] {
        let id = format!("ipc.project.{}", wake.id());
        rows.push(
            Row::not_built(
                &id,
                GROUP,
                format!("project round trip master->slave->master, {}", wake.label()),
                "shared messages/services (foundation)",
            )
            .vs(&format!("ipc.bare.{}", wake.id())),
        );
    }
    rows
}
