//! Integration tests of the foundation: the real `master` and `slave` processes over iceoryx2,
//! with injected delay and loss, peer crashes (SIGKILL) and restarts, clean shutdown, bad input.
//!
//! Each test uses its own iceoryx2 prefix, so they run in parallel without seeing each other.
//! Bounds are generous where timing depends on machine load.

use std::time::{Duration, Instant};

use shared::messages::vehicle_fault;
use tests::{num, run_to_end, StateProbe as Probe, TestEnv};

const T: Duration = Duration::from_secs(60);

#[test]
fn commands_and_states_flow_both_ways() -> anyhow::Result<()> {
    let env = TestEnv::new("flow")?;
    let mut slave = env.spawn("slave", "slave", &["--duration-s", "8"])?;
    Probe::wait_until_slave_runs(&env.prefix, Duration::from_secs(15))?;
    let mut master = env.spawn(
        "master",
        "master",
        &["--duration-s", "4", "--joystick", "scripted:constant:10,3"],
    )?;
    master.wait_success(T)?;
    slave.wait_success(T)?;
    let m = env.summary("master")?;
    let s = env.summary("slave")?;
    assert_eq!(num(&m, "/commands_sent")?, 200.0, "{m}");
    // Master -> slave: nearly every command arrives (the first may precede the connection).
    let received = num(&s, "/commands_received")?;
    assert!(received >= 190.0, "slave received {received} of 200: {s}");
    // Slave -> master: states arrive for most of the master's 4 s.
    let states = num(&m, "/states_received")?;
    assert!(states >= 150.0, "master received {states} states: {m}");
    // 10 N -> 1 m/s and 3 N -> 0.085 rad: the vehicle drove forward and turned left.
    assert!(num(&s, "/distance_m")? > 2.5, "{s}");
    assert!(num(&s, "/final_pose/theta")? > 0.05, "{s}");
    // The master stopped first: the slave saw the link go stale once and braked.
    assert_eq!(num(&s, "/stops_for_stale_link")?, 1.0, "{s}");
    assert_eq!(num(&s, "/commands_lost")?, 0.0, "{s}");
    Ok(())
}

#[test]
fn delay_100ms_gives_command_age_p50_of_100ms() -> anyhow::Result<()> {
    let env = TestEnv::new("delay")?;
    let mut slave = env.spawn(
        "slave",
        "slave",
        &["--duration-s", "8", "--delay-ms", "100"],
    )?;
    Probe::wait_until_slave_runs(&env.prefix, Duration::from_secs(15))?;
    let mut master = env.spawn(
        "master",
        "master",
        &[
            "--duration-s",
            "4",
            "--delay-ms",
            "100",
            "--joystick",
            "scripted:constant:5,0",
        ],
    )?;
    master.wait_success(T)?;
    slave.wait_success(T)?;
    let s = env.summary("slave")?;
    let p50 = num(&s, "/command_age_ms/p50")?;
    assert!(
        (95.0..=105.0).contains(&p50),
        "command age p50 {p50} ms: {s}"
    );
    assert!(num(&s, "/commands_received")? >= 190.0, "{s}");
    // The other direction is delayed too (the master samples at 50 Hz: +0..20 ms).
    let m = env.summary("master")?;
    let state_p50 = num(&m, "/state_age_ms/p50")?;
    assert!(
        (100.0..=125.0).contains(&state_p50),
        "state age p50 {state_p50} ms: {m}"
    );
    Ok(())
}

#[test]
fn loss_20_percent_is_counted() -> anyhow::Result<()> {
    let env = TestEnv::new("loss")?;
    let mut slave = env.spawn(
        "slave",
        "slave",
        &["--duration-s", "10", "--loss", "0.2", "--seed", "7"],
    )?;
    Probe::wait_until_slave_runs(&env.prefix, Duration::from_secs(15))?;
    let mut master = env.spawn(
        "master",
        "master",
        &["--duration-s", "6", "--loss", "0.2", "--seed", "7"],
    )?;
    master.wait_success(T)?;
    slave.wait_success(T)?;
    let s = env.summary("slave")?;
    let lost = num(&s, "/commands_lost")?;
    let received = num(&s, "/commands_received")?;
    let rate = lost / (lost + received);
    assert!(
        (0.14..=0.26).contains(&rate),
        "loss rate {rate} ({lost} lost, {received} received): {s}"
    );
    assert!(lost + received >= 290.0, "{s}");
    let m = env.summary("master")?;
    let s_lost = num(&m, "/states_lost")?;
    assert!(s_lost > 0.0, "the state direction is lossy too: {m}");
    Ok(())
}

#[test]
fn killing_the_master_stops_the_vehicle_and_a_restart_resumes() -> anyhow::Result<()> {
    let env = TestEnv::new("kill_master")?;
    let mut slave = env.spawn("slave", "slave", &["--duration-s", "40"])?;
    let mut probe = Probe::new(&env.prefix)?;
    probe.wait_for(Duration::from_secs(15), |_| true)?;
    let mut master = env.spawn(
        "master",
        "master1",
        &["--joystick", "scripted:constant:20,0"],
    )?;
    // 20 N -> 2 m/s.
    probe.wait_for(Duration::from_secs(15), |s| s.state.v_mps > 1.9)?;
    master.kill9()?;
    let t_kill = Instant::now();
    // Stale after 250 ms, then 2 m/s at a_max = 2 m/s^2 stops in 1 s.
    let stopped = probe.wait_for(Duration::from_secs(15), |s| {
        s.state.v_mps == 0.0 && s.fault_flags & vehicle_fault::COMMAND_STALE != 0
    })?;
    let stop_time = t_kill.elapsed();
    assert!(
        stop_time >= Duration::from_millis(1_000),
        "stopped too fast: {stop_time:?}"
    );
    assert_eq!(
        stopped.state.x_m,
        probe
            .wait_for(Duration::from_secs(5), |s| s.seq > stopped.seq + 10)?
            .state
            .x_m,
        "stays stopped"
    );
    // Give the slave time for its once-a-second dead-node cleanup.
    std::thread::sleep(Duration::from_millis(2_500));
    let mut master2 = env.spawn(
        "master",
        "master2",
        &["--duration-s", "6", "--joystick", "scripted:constant:10,0"],
    )?;
    let resumed = probe.wait_for(Duration::from_secs(15), |s| {
        s.state.v_mps > 0.9 && s.fault_flags == 0
    })?;
    assert!(
        resumed.applied_command_seq < 1_000,
        "driven by the new master (sequence restarted)"
    );
    master2.wait_success(T)?;
    slave.signal(libc::SIGINT)?;
    slave.wait_success(T)?;
    let s = env.summary("slave")?;
    assert!(
        num(&s, "/stops_for_stale_link")? >= 1.0,
        "the kill made it stop: {s}"
    );
    assert!(num(&s, "/master_restarts")? >= 1.0, "{s}");
    let cleaned = num(&s, "/dead_nodes_cleaned")?;
    let m2 = env.summary("master2")?;
    assert!(
        cleaned >= 1.0,
        "the slave must have removed the killed master's stale node: slave {s}, master2 {m2}"
    );
    Ok(())
}

#[test]
fn killing_the_slave_raises_a_master_fault_and_a_restart_recovers() -> anyhow::Result<()> {
    let env = TestEnv::new("kill_slave")?;
    let mut master = env.spawn(
        "master",
        "master",
        &["--duration-s", "12", "--joystick", "scripted:constant:10,0"],
    )?;
    let mut slave = env.spawn("slave", "slave1", &[])?;
    std::thread::sleep(Duration::from_secs(3));
    slave.kill9()?;
    std::thread::sleep(Duration::from_secs(3));
    let mut slave2 = env.spawn("slave", "slave2", &["--duration-s", "20"])?;
    master.wait_success(T)?;
    slave2.signal(libc::SIGTERM)?;
    slave2.wait_success(T)?;
    let m = env.summary("master")?;
    assert_eq!(
        num(&m, "/faults")?,
        1.0,
        "one stale-state fault after the kill: {m}"
    );
    // ~3 s stale at 50 Hz, plus the cycles before the first state.
    let stale = num(&m, "/stale_cycles")?;
    assert!(
        (100.0..=300.0).contains(&stale),
        "stale cycles {stale}: {m}"
    );
    assert_eq!(
        m.pointer("/stale_at_exit").and_then(|v| v.as_bool()),
        Some(false),
        "recovered: {m}"
    );
    let s2 = env.summary("slave2")?;
    assert!(num(&s2, "/commands_received")? > 100.0, "{s2}");
    Ok(())
}

#[test]
fn sigint_ends_both_loops_cleanly_with_a_summary() -> anyhow::Result<()> {
    let env = TestEnv::new("sigint")?;
    let mut slave = env.spawn("slave", "slave", &[])?;
    let mut master = env.spawn("master", "master", &[])?;
    std::thread::sleep(Duration::from_secs(2));
    master.signal(libc::SIGINT)?;
    slave.signal(libc::SIGTERM)?;
    master.wait_success(T)?;
    slave.wait_success(T)?;
    assert!(num(&env.summary("master")?, "/cycles")? >= 50.0);
    assert!(num(&env.summary("slave")?, "/cycles")? >= 50.0);
    Ok(())
}

#[test]
fn master_10s_runs_500_cycles_on_absolute_deadlines() -> anyhow::Result<()> {
    let env = TestEnv::new("rate")?;
    let mut master = env.spawn("master", "master", &["--duration-s", "10"])?;
    master.wait_success(T)?;
    let m = env.summary("master")?;
    let cycles = num(&m, "/cycles")?;
    let missed = num(&m, "/missed_periods")?;
    // Skip-and-count: every period of the 10 s is either run or counted as missed.
    assert!(
        ((cycles + missed) - 500.0).abs() <= 1.0,
        "cycles {cycles} + missed {missed}: {m}"
    );
    // On an idle machine missed = 0; a loaded 2-core CI machine may lose a few periods.
    assert!(missed <= 5.0, "missed {missed}: {m}");
    assert!(num(&m, "/lateness_us/p50")? < 5_000.0, "{m}");
    Ok(())
}

fn assert_clean_error(bin: &str, args: &[&str], needles: &[&str]) -> anyhow::Result<()> {
    let (st, err) = run_to_end(bin, args, T)?;
    assert!(!st.success(), "{bin} {args:?} must fail");
    assert_eq!(
        st.code(),
        Some(1),
        "{bin} {args:?}: exit {st}, stderr {err}"
    );
    assert!(!err.contains("panicked"), "{bin} {args:?} panicked: {err}");
    for n in needles {
        assert!(err.contains(n), "{bin} {args:?}: stderr lacks {n:?}: {err}");
    }
    Ok(())
}

#[test]
fn bad_input_is_rejected_with_clear_messages_and_no_panic() -> anyhow::Result<()> {
    let env = TestEnv::new("bad")?;
    let p = env.prefix.as_str();
    let bad_cfg = env.path("bad.toml");
    std::fs::write(
        &bad_cfg,
        "seed = 1\n[delay.master_to_slave]\nloss = = 0.2\n",
    )?;
    let range_cfg = env.path("range.toml");
    std::fs::write(
        &range_cfg,
        "[rates]\nmaster_hz = 50.0\n\n[delay.slave_to_master]\njitter_ms = -4.0\n",
    )?;
    let unknown_cfg = env.path("unknown.toml");
    std::fs::write(&unknown_cfg, "[gains]\nk_f1 = 0.1\n")?;
    let bad_scn = env.path("scenario.toml");
    std::fs::write(&bad_scn, "[bounds]\nx_min = -1.0\nx_max = 1.0\ny_min = -1.0\ny_max = 1.0\n[[case]]\nid = 1\nstart = { x = 0.0, y = 0.0, theta = 0.0 }\ngoal = { x = 0.5, y = 0.0, theta = 0.0, z = 3.0 }\n")?;
    let bad_csv = env.path("forces.csv");
    std::fs::write(&bad_csv, "t,f1,f2\n0,1,2\n0.5,abc,2\n")?;
    let bad_cfg_s = bad_cfg.display().to_string();
    let range_cfg_s = range_cfg.display().to_string();
    let unknown_cfg_s = unknown_cfg.display().to_string();
    let bad_scn_s = bad_scn.display().to_string();
    let csv_spec = format!("scripted:csv:{}", bad_csv.display());
    for bin in ["master", "slave"] {
        assert_clean_error(
            bin,
            &["--iox-prefix", p, "--delay-ms", "-5"],
            &["--delay-ms", "-5"],
        )?;
        assert_clean_error(
            bin,
            &["--iox-prefix", p, "--loss", "1.5"],
            &["--loss", "1.5"],
        )?;
        assert_clean_error(
            bin,
            &["--iox-prefix", p, "--jitter-ms", "NaN"],
            &["--jitter-ms"],
        )?;
        assert_clean_error(
            bin,
            &["--iox-prefix", p, "--duration-s", "-1"],
            &["--duration-s"],
        )?;
        assert_clean_error(
            bin,
            &["--iox-prefix", p, "--config", &bad_cfg_s],
            &[&format!("{bad_cfg_s}:3:")],
        )?;
        assert_clean_error(
            bin,
            &["--iox-prefix", p, "--config", &range_cfg_s],
            &[
                &format!("{range_cfg_s}:5:"),
                "delay.slave_to_master.jitter_ms",
            ],
        )?;
        assert_clean_error(
            bin,
            &["--iox-prefix", p, "--config", &unknown_cfg_s],
            &[&format!("{unknown_cfg_s}:2:"), "k_f1"],
        )?;
        assert_clean_error(bin, &["--iox-prefix", "bad/prefix"], &["prefix"])?;
    }
    assert_clean_error(
        "master",
        &["--iox-prefix", p, "--joystick", "scripted:constant:NaN,0"],
        &["finite"],
    )?;
    assert_clean_error(
        "master",
        &["--iox-prefix", p, "--joystick", "scripted:constant:1"],
        &["expected 2"],
    )?;
    assert_clean_error(
        "master",
        &["--iox-prefix", p, "--joystick", &csv_spec],
        &[&format!("{}:3: f1", bad_csv.display())],
    )?;
    assert_clean_error(
        "slave",
        &["--iox-prefix", p, "--scenario", &bad_scn_s],
        &[&format!("{bad_scn_s}:9:"), "unknown field `z`"],
    )?;
    assert_clean_error(
        "slave",
        &["--iox-prefix", p, "--scenario", "/nonexistent/scn.toml"],
        &["/nonexistent/scn.toml"],
    )?;
    let paper = tests::workspace_file("scenarios/paper.toml")
        .display()
        .to_string();
    assert_clean_error(
        "slave",
        &["--iox-prefix", p, "--scenario", &paper, "--case", "9"],
        &["no case with id 9"],
    )?;
    Ok(())
}

#[test]
fn slave_starts_at_the_scenario_case_pose() -> anyhow::Result<()> {
    let env = TestEnv::new("scenario")?;
    let paper = tests::workspace_file("scenarios/paper.toml")
        .display()
        .to_string();
    let mut slave = env.spawn(
        "slave",
        "slave",
        &["--duration-s", "1", "--scenario", &paper, "--case", "2"],
    )?;
    slave.wait_success(T)?;
    let s = env.summary("slave")?;
    let sc = shared::scenario::Scenario::load(&paper)?;
    let start = sc.case(2)?.start;
    assert!((num(&s, "/final_pose/x")? - start.x).abs() < 1e-9, "{s}");
    assert!((num(&s, "/final_pose/y")? - start.y).abs() < 1e-9, "{s}");
    assert_eq!(num(&s, "/obstacles")?, sc.case(2)?.obstacles.len() as f64);
    assert_eq!(
        num(&s, "/distance_m")?,
        0.0,
        "no master: the vehicle holds still"
    );
    Ok(())
}
