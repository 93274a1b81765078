//! The `slave` binary in `--session` mode as a process: a session that cannot start is reported
//! once and the process exits non-zero (no fallback to direct drive); the summary, the
//! stale-link events and the dead-node cleanup follow the session that drove the vehicle.

use std::time::Duration;

use shared::messages::{planner_status, vehicle_fault};
use tests::{num, workspace_file, StateProbe as Probe, TestEnv};

const T: Duration = Duration::from_secs(90);

/// The shipped model with every state's mean force scaled down to a tenth of a newton: it
/// loads, but no push could ever reach the decoder's deadband.
fn weak_model() -> String {
    let text = std::fs::read_to_string(workspace_file("models/hir_default.toml")).unwrap();
    text.lines()
        .map(|l| {
            if l.starts_with("mean_n = ") {
                "mean_n = [0.1, 0.0]".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn a_session_that_cannot_start_is_reported_once_and_the_slave_exits_non_zero() -> anyhow::Result<()>
{
    let env = TestEnv::new("session_fails")?;
    let model = env.path("weak.toml");
    std::fs::write(&model, weak_model())?;
    let scenario = workspace_file("scenarios/paper.toml");
    let mut slave = env.spawn(
        "slave",
        "slave",
        &[
            "--scenario",
            &scenario.display().to_string(),
            "--case",
            "1",
            "--session",
            "--hir-model",
            &model.display().to_string(),
            "--duration-s",
            "20",
        ],
    )?;
    let status = slave.wait_timeout(T)?;
    assert!(!status.success(), "the slave must fail: {status}");
    assert_eq!(status.code(), Some(1), "{status}");
    let err = slave.stderr();
    assert_eq!(
        err.matches("cannot start the session").count(),
        1,
        "reported exactly once: {err}"
    );
    assert!(err.contains("below the decoder's deadband"), "{err}");
    // It failed before the loop: no summary of a run that never was.
    assert!(!env.path("slave.json").exists());
    Ok(())
}

#[test]
fn the_session_mode_summary_stale_events_and_cleanup_follow_the_session() -> anyhow::Result<()> {
    let env = TestEnv::new("session_shell")?;
    let scenario = workspace_file("scenarios/paper.toml");
    let mut slave = env.spawn(
        "slave",
        "slave",
        &[
            "--scenario",
            &scenario.display().to_string(),
            "--case",
            "1",
            "--session",
            "--duration-s",
            "60",
        ],
    )?;
    let mut probe = Probe::new(&env.prefix)?;
    probe.wait_for(Duration::from_secs(30), |_| true)?;
    let mut master = env.spawn(
        "master",
        "master",
        &["--joystick", "scripted:constant:20,0"],
    )?;
    // The session tracks its plan at the operator's speed (20 N -> 2 m/s).
    probe.wait_for(Duration::from_secs(40), |s| {
        s.planner_status == planner_status::TRACKING && s.state.v_mps > 1.0
    })?;
    master.kill9()?;
    // The session's link goes stale and the vehicle brakes to a stop.
    let stopped = probe.wait_for(Duration::from_secs(20), |s| {
        s.state.v_mps == 0.0 && s.fault_flags & vehicle_fault::COMMAND_STALE != 0
    })?;
    // Time for the once-a-second dead-node cleanup of the killed master.
    std::thread::sleep(Duration::from_millis(2_500));
    slave.signal(libc::SIGINT)?;
    slave.wait_success(T)?;
    let s = env.summary("slave")?;
    assert!(!s["session"].is_null(), "session counters present: {s}");
    let session_cycles = num(&s, "/session/cycles")?;
    assert!(session_cycles > 50.0, "{s}");
    assert!(num(&s, "/cycles")? >= session_cycles, "{s}");
    let distance = num(&s, "/distance_m")?;
    assert!(distance > 1.0, "the session drove: {s}");
    assert_eq!(distance, num(&s, "/session/distance_m")?, "{s}");
    assert!(num(&s, "/stops_for_stale_link")? >= 1.0, "{s}");
    // The final pose is where the session's vehicle stopped.
    for (k, v) in [("x", stopped.state.x_m), ("y", stopped.state.y_m)] {
        let f = num(&s, &format!("/final_pose/{k}"))?;
        assert!((f - v).abs() < 1e-6, "final {k} {f} vs stopped {v}: {s}");
    }
    let events: Vec<String> = s["events"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|e| e["event"].as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default();
    assert!(
        events.iter().any(|e| e == "command_stale_braking"),
        "stale event from the session: {events:?}"
    );
    assert!(num(&s, "/dead_nodes_cleaned")? >= 1.0, "{s}");
    Ok(())
}
