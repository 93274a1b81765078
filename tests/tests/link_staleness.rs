//! The two-host staleness policy with the real `slave` process: the test publishes operator
//! commands of a chosen age and, when a phase calls for it, the link statistics a bridge would
//! publish on the vehicle's host. Without statistics the configured timeout holds (one-host
//! behaviour); with them the command timeout grows with the measured one-way delay up to the
//! cap, beyond which the vehicle brakes. No bridge, no root: the statistics are synthetic.

use std::time::Duration;

use hsc_ipc::link_stats::link_stats_qos;
use hsc_ipc::node::{IpcNode, LinkSender};
use hsc_ipc::qos::link_qos;
use shared::clock::monotonic_ns;
use shared::config::Config;
use shared::link::OPERATOR_COMMAND_SERVICE;
use shared::link_stats::{link_flags, LinkStats, LINK_STATS_SERVICE};
use shared::messages::{vehicle_fault, OperatorCommand, VehicleState};
use tests::{num, StateProbe, TestEnv};

const MS: u64 = 1_000_000;

/// Publishes commands `age_ms` old at 50 Hz (and statistics with `one_way_ms` at 10 Hz when
/// given) for `duration`, then returns the newest vehicle state.
fn phase(
    cmds: &mut LinkSender<OperatorCommand>,
    stats: &mut LinkSender<LinkStats>,
    probe: &mut StateProbe,
    seq: &mut u64,
    age_ms: u64,
    one_way_ms: Option<u64>,
    duration: Duration,
) -> VehicleState {
    let end = monotonic_ns() + duration.as_nanos() as u64;
    let mut i = 0u64;
    while monotonic_ns() < end {
        let now = monotonic_ns();
        cmds.send(OperatorCommand {
            seq: *seq,
            stamp_ns: now - age_ms * MS,
            f1_n: 10.0,
            speed_ref_mps: 1.0,
            ..Default::default()
        })
        .unwrap();
        *seq += 1;
        if let Some(d) = one_way_ms.filter(|_| i.is_multiple_of(5)) {
            stats
                .send(LinkStats {
                    seq: i / 5,
                    stamp_ns: now,
                    rtt_p50_ns: 2 * d * MS,
                    rx_age_p50_ns: d * MS,
                    flags: link_flags::PEER_PRESENT | link_flags::ESTIMATE_VALID,
                    ..Default::default()
                })
                .unwrap();
        }
        i += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
    probe.wait_for(Duration::from_secs(5), |_| true).unwrap()
}

#[test]
fn the_command_timeout_follows_the_measured_delay_up_to_the_cap() -> anyhow::Result<()> {
    let env = TestEnv::new("staleness")?;
    let mut slave = env.spawn("slave", "slave", &["--duration-s", "12"])?;
    StateProbe::wait_until_slave_runs(&env.prefix, Duration::from_secs(15))?;
    let node = IpcNode::new(&env.prefix, "test_master")?;
    let c = Config::default();
    let mut cmds = node.sender::<OperatorCommand>(
        OPERATOR_COMMAND_SERVICE,
        &link_qos(&c.link, c.rates.master_hz),
    )?;
    let mut stats = node.sender::<LinkStats>(LINK_STATS_SERVICE, &link_stats_qos())?;
    let mut probe = StateProbe::new(&env.prefix)?;
    let mut seq = 0;
    let second = Duration::from_secs(2);

    // No bridge: the configured 250 ms timeout; 350 ms old commands are stale.
    let s = phase(
        &mut cmds, &mut stats, &mut probe, &mut seq, 350, None, second,
    );
    assert_ne!(s.fault_flags & vehicle_fault::COMMAND_STALE, 0, "{s:?}");
    assert!(s.state.v_mps < 0.05, "{s:?}");
    // A bridge measures 150 ms one way (300 ms round trip): timeout 400 ms, the vehicle drives.
    let s = phase(
        &mut cmds,
        &mut stats,
        &mut probe,
        &mut seq,
        350,
        Some(150),
        second,
    );
    assert_eq!(s.fault_flags & vehicle_fault::COMMAND_STALE, 0, "{s:?}");
    assert!(s.state.v_mps > 0.5, "{s:?}");
    // 600 ms one way: the timeout stops at the 450 ms cap, commands are older, the vehicle brakes.
    let s = phase(
        &mut cmds,
        &mut stats,
        &mut probe,
        &mut seq,
        600,
        Some(600),
        second,
    );
    assert_ne!(s.fault_flags & vehicle_fault::COMMAND_STALE, 0, "{s:?}");
    assert!(s.state.v_mps < 0.05, "{s:?}");
    // The bridge goes away: the configured timeout is back (350 ms old commands are stale again
    // although they were fresh under the bridge's 400 ms).
    let s = phase(
        &mut cmds, &mut stats, &mut probe, &mut seq, 350, None, second,
    );
    assert_ne!(s.fault_flags & vehicle_fault::COMMAND_STALE, 0, "{s:?}");

    drop(cmds);
    slave.wait_success(Duration::from_secs(60))?;
    let sum = env.summary("slave")?;
    assert!(num(&sum, "/stops_for_stale_link")? >= 2.0, "{sum}");
    assert!(num(&sum, "/link/stats_received")? >= 15.0, "{sum}");
    let max = num(&sum, "/link/command_timeout_ms/max")?;
    assert!((449.0..=451.0).contains(&max), "{sum}");
    assert!(num(&sum, "/link/command_timeout_ms/p50")? >= 399.0, "{sum}");
    Ok(())
}
