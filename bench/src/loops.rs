//! The `loop` bench group: 50 Hz wake-up lateness of the master's hard-rate loop (and its work
//! time) against the bare `clock_nanosleep(TIMER_ABSTIME)` loop and `cyclictest`, each with and
//! without SCHED_FIFO, all in the same run.

use crate::cli::Settings;
use crate::cyclictest;
use crate::master_loop::run_master;
use crate::procs::find_bin;
use crate::sleep_loop::run_bare_loop;
use crate::table::{Baseline, Outcome, Row};

const GROUP: &str = "loop";

/// The loop period, ns (50 Hz).
pub const PERIOD_NS: u64 = 20_000_000;

/// Cycles of a loop lasting `duration_s` at 50 Hz (at least 1).
pub fn cycles_for(duration_s: f64) -> u64 {
    ((duration_s * 1e9 / PERIOD_NS as f64).round() as u64).max(1)
}

fn sched_label(realtime: bool) -> &'static str {
    if realtime {
        "SCHED_FIFO"
    } else {
        "SCHED_OTHER"
    }
}

fn sched_id(realtime: bool) -> &'static str {
    if realtime {
        "fifo"
    } else {
        "other"
    }
}

/// Runs the group and returns its rows.
pub fn run(settings: &Settings, progress: &mut dyn FnMut(&str)) -> Vec<Row> {
    let cycles = cycles_for(settings.loop_duration_s);
    let mut rows = Vec::new();
    for realtime in [false, true] {
        let id = format!("loop.bare.{}", sched_id(realtime));
        progress(&id);
        let run = run_bare_loop(PERIOD_NS, cycles, realtime);
        let name = format!(
            "bare clock_nanosleep 50 Hz lateness, {}",
            sched_label(realtime)
        );
        let mut note = format!("{} cycles, {} missed", run.cycles, run.missed_periods);
        if let Some(g) = &run.grant {
            note.push_str(&format!("; {}", g.describe()));
        }
        let row = match run.lateness {
            Some(s) => Row::measured(&id, GROUP, name, s),
            None => Row::with_outcome(&id, GROUP, name, Outcome::Failed("no cycles".into())),
        };
        rows.push(row.as_baseline().note(note));
    }
    let exe = cyclictest::find();
    for realtime in [false, true] {
        let id = format!("loop.cyclictest.{}", sched_id(realtime));
        let name = format!("cyclictest 50 Hz lateness, {}", sched_label(realtime));
        let row = match &exe {
            None => Row::with_outcome(
                &id,
                GROUP,
                name,
                Outcome::Unavailable(cyclictest::CyclictestError::NotInstalled.to_string()),
            ),
            Some(exe) => {
                progress(&id);
                match cyclictest::run(exe, PERIOD_NS / 1_000, cycles, realtime) {
                    Ok(s) => Row::measured(&id, GROUP, name, s)
                        .note(format!("{}; 1 us resolution", exe.display())),
                    Err(e) => Row::with_outcome(&id, GROUP, name, Outcome::Failed(e.to_string())),
                }
            }
        };
        rows.push(row.vs(&format!("loop.bare.{}", sched_id(realtime))));
    }
    let master = find_bin(&settings.bin_dir, "master");
    for realtime in [false, true] {
        let flag = if realtime { " --realtime" } else { "" };
        let sid = sched_id(realtime);
        let lat_id = format!("loop.master.lateness.{sid}");
        let work_id = format!("loop.master.work.{sid}");
        let lat_name = format!("master 50 Hz loop lateness{flag}");
        let work_name = format!("master 50 Hz loop work time{flag}");
        let period = Baseline::Constant {
            ns: PERIOD_NS,
            label: "period".into(),
        };
        let (lat_row, work_row) = match &master {
            None => (
                Row::not_built(&lat_id, GROUP, lat_name, "master binary"),
                Row::not_built(&work_id, GROUP, work_name, "master binary"),
            ),
            Some(exe) => {
                progress(&lat_id);
                match run_master(exe, settings.loop_duration_s, realtime) {
                    Ok(run) => {
                        let note = format!(
                            "{} cycles, {} missed{}; master alone (no slave), scripted force",
                            run.cycles,
                            run.missed_periods,
                            if realtime {
                                if run.realtime_fifo {
                                    "; SCHED_FIFO granted"
                                } else {
                                    "; SCHED_FIFO refused"
                                }
                            } else {
                                ""
                            }
                        );
                        let lat = match run.lateness {
                            Some(s) => Row::measured(&lat_id, GROUP, lat_name, s),
                            None => Row::with_outcome(
                                &lat_id,
                                GROUP,
                                lat_name,
                                Outcome::Failed("empty cycle log".into()),
                            ),
                        };
                        let work = match run.work {
                            Some(s) => Row::measured(&work_id, GROUP, work_name, s),
                            None => Row::with_outcome(
                                &work_id,
                                GROUP,
                                work_name,
                                Outcome::Failed("empty cycle log".into()),
                            ),
                        };
                        (lat.note(note.clone()), work.note(note))
                    }
                    Err(e) => (
                        Row::with_outcome(&lat_id, GROUP, lat_name, Outcome::Failed(e.to_string())),
                        Row::with_outcome(
                            &work_id,
                            GROUP,
                            work_name,
                            Outcome::Failed(e.to_string()),
                        ),
                    ),
                }
            }
        };
        rows.push(lat_row.vs(&format!("loop.bare.{sid}")));
        rows.push(work_row.baseline(period));
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycles_follow_the_duration() {
        assert_eq!(cycles_for(60.0), 3_000);
        assert_eq!(cycles_for(5.0), 250);
        assert_eq!(cycles_for(0.001), 1);
    }
}
