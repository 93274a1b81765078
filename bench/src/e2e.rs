//! The `e2e` bench group: end-to-end latencies of the running system, excluding the injected
//! delay: a force step at the emulated joystick -> speed reference at the slave -> vehicle
//! response -> haptic cue back at the emulator; and intention change -> adopted splice.

use crate::cli::Settings;
use crate::table::Row;

const GROUP: &str = "e2e";

/// Runs the group and returns its rows.
pub fn run(_settings: &Settings, _progress: &mut dyn FnMut(&str)) -> Vec<Row> {
    vec![
        Row::not_built(
            "e2e.force_to_cue",
            GROUP,
            "force step at joystick-emu -> slave speed ref -> vehicle -> cue at emulator",
            "master/slave/joystick-emu",
        ),
        Row::not_built(
            "e2e.intention_to_splice",
            GROUP,
            "intention change -> adopted spliced trajectory",
            "slave think worker (splice/e2e)",
        ),
    ]
}
