//! The `ipc` bench group: the round trip master -> slave -> master through the project's own
//! services and message types (zero injected delay) against the bare iceoryx2 ping-pong of the
//! same payload sizes, each busy-polling and event-driven, all in the same run.

use crate::cli::Settings;
use crate::ipc_bare::{ping_pong, Wake};
use crate::project_link::{round_trip, COMMAND_BYTES, STATE_BYTES};
use crate::table::{Outcome, Row};

/// Words (u64) of the outbound payload: the size of `OperatorCommand`.
pub const OUT_WORDS: usize = COMMAND_BYTES.div_ceil(8);
/// Words (u64) of the return payload: the size of `VehicleState`.
pub const BACK_WORDS: usize = STATE_BYTES.div_ceil(8);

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
        progress(&id);
        let name = format!(
            "project link master->slave->master (OperatorCommand {COMMAND_BYTES} B / VehicleState {STATE_BYTES} B), {}",
            wake.label()
        );
        let row = match round_trip(settings.ipc_round_trips, settings.ipc_warmup, wake) {
            Ok(s) => Row::measured(&id, GROUP, name, s),
            Err(e) => Row::with_outcome(&id, GROUP, name, Outcome::Failed(e.to_string())),
        };
        let note = match wake {
            Wake::BusyPoll => "hsc_ipc::node LinkSender (notifies its wake-up event, no listener)/LinkReceiver + DelayLine (0 ms), link_qos",
            Wake::Event => {
                "as busy-poll, each side sleeping on the link's wake-up event (hsc_ipc::wake)"
            }
        };
        rows.push(row.vs(&format!("ipc.bare.{}", wake.id())).note(note));
    }
    rows
}
