//! The wake-up event of a link service: a send wakes a listener (also one already asleep in
//! another thread), a send without a listener is delivered and not an error, short timeouts do
//! not turn into "forever", and a listener beyond the service's limit is a typed error.

use std::sync::mpsc;
use std::time::Duration;

use hsc_ipc::node::{IpcError, IpcNode};
use hsc_ipc::qos::link_qos;
use hsc_ipc::wake::{wake_service_name, WaitOutcome};
use shared::clock::monotonic_ns;
use shared::delay_line::DelayProfile;
use shared::link::LinkConfig;
use shared::messages::OperatorCommand;

const SERVICE: &str = "wake_test/cmd";

fn prefix(name: &str) -> String {
    format!("hsct_wake_{name}_{}_", std::process::id())
}

fn remove_files(prefix: &str) {
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

fn cmd(seq: u64) -> OperatorCommand {
    OperatorCommand {
        seq,
        stamp_ns: monotonic_ns(),
        ..Default::default()
    }
}

#[test]
fn a_send_wakes_the_listener_once_and_a_consumed_wake_up_times_out() {
    let p = prefix("once");
    {
        let node = IpcNode::new(&p, "wake_once").unwrap();
        let qos = link_qos(&LinkConfig::default(), 50.0);
        let wake = node.wake_listener(SERVICE, &qos).unwrap();
        assert_eq!(wake.service(), SERVICE);
        let mut tx = node.sender::<OperatorCommand>(SERVICE, &qos).unwrap();
        assert_eq!(
            wake.wait_ns(0).unwrap(),
            WaitOutcome::TimedOut,
            "nothing sent yet"
        );

        // Sent before the wait: the wake-up is pending, the wait returns at once.
        tx.send(cmd(0)).unwrap();
        tx.send(cmd(1)).unwrap();
        assert_eq!(wake.wait_ns(10_000_000_000).unwrap(), WaitOutcome::Sent);
        // Both sends were consumed by that one wait.
        assert_eq!(wake.wait_ns(1_000_000).unwrap(), WaitOutcome::TimedOut);
        assert_eq!(tx.woken(), 2, "each send reached the one listener");
        assert_eq!(tx.wake_failed(), 0);
    }
    remove_files(&p);
}

#[test]
fn a_send_from_another_thread_wakes_a_sleeping_listener() {
    let p = prefix("thread");
    {
        let node = IpcNode::new(&p, "wake_reader").unwrap();
        let qos = link_qos(&LinkConfig::default(), 50.0);
        let mut rx = node
            .receiver::<OperatorCommand>(SERVICE, &qos, DelayProfile::default(), 0)
            .unwrap();
        let wake = node.wake_listener(SERVICE, &qos).unwrap();
        let (asleep_tx, asleep_rx) = mpsc::channel::<()>();
        let (taken_tx, taken_rx) = mpsc::channel::<()>();
        let p2 = p.clone();
        let sender = std::thread::spawn(move || {
            let node = IpcNode::new(&p2, "wake_writer").unwrap();
            let mut tx = node.sender::<OperatorCommand>(SERVICE, &qos).unwrap();
            asleep_rx.recv().unwrap();
            std::thread::sleep(Duration::from_millis(20));
            tx.send(cmd(7)).unwrap();
            // The publisher stays until the reader has taken the sample (iceoryx2 drops the
            // samples of a publisher that is gone).
            taken_rx.recv().unwrap();
            tx.woken()
        });
        asleep_tx.send(()).unwrap();
        // A one-minute timeout: `Sent` means the send ended the wait, not the timeout.
        assert_eq!(wake.wait_ns(60_000_000_000).unwrap(), WaitOutcome::Sent);
        rx.pump().unwrap();
        let r = rx
            .pop_due(u64::MAX)
            .expect("the sample is there when woken");
        assert_eq!(r.item.payload().seq, 7);
        taken_tx.send(()).unwrap();
        assert_eq!(sender.join().unwrap(), 1);
    }
    remove_files(&p);
}

#[test]
fn a_send_without_a_listener_is_delivered_and_not_an_error() {
    let p = prefix("none");
    {
        let node = IpcNode::new(&p, "wake_none").unwrap();
        let qos = link_qos(&LinkConfig::default(), 50.0);
        let mut rx = node
            .receiver::<OperatorCommand>(SERVICE, &qos, DelayProfile::default(), 0)
            .unwrap();
        let mut tx = node.sender::<OperatorCommand>(SERVICE, &qos).unwrap();
        for seq in 0..3 {
            assert_eq!(tx.send(cmd(seq)).unwrap(), 1, "reached the subscriber");
        }
        assert_eq!((tx.sent(), tx.woken(), tx.wake_failed()), (3, 0, 0));
        rx.pump().unwrap();
        let seqs: Vec<u64> =
            std::iter::from_fn(|| rx.pop_due(u64::MAX).map(|r| r.item.payload().seq)).collect();
        assert_eq!(seqs, vec![0, 1, 2]);

        // A listener that comes later is reached by the next send only.
        let wake = node.wake_listener(SERVICE, &qos).unwrap();
        assert_eq!(wake.wait_ns(0).unwrap(), WaitOutcome::TimedOut);
        tx.send(cmd(3)).unwrap();
        assert_eq!(tx.woken(), 1);
        assert_eq!(wake.wait_ns(0).unwrap(), WaitOutcome::Sent);
    }
    remove_files(&p);
}

#[test]
fn a_sub_microsecond_timeout_times_out_instead_of_blocking() {
    let p = prefix("short");
    let (done_tx, done_rx) = mpsc::channel();
    let p2 = p.clone();
    // In a thread, so that a wait that never returns fails the test instead of hanging it.
    std::thread::spawn(move || {
        let node = IpcNode::new(&p2, "wake_short").unwrap();
        let qos = link_qos(&LinkConfig::default(), 50.0);
        let wake = node.wake_listener(SERVICE, &qos).unwrap();
        let _ = done_tx.send((wake.wait_ns(1).unwrap(), wake.wait_ns(999).unwrap()));
    });
    let got = done_rx.recv_timeout(Duration::from_secs(30));
    assert_eq!(got, Ok((WaitOutcome::TimedOut, WaitOutcome::TimedOut)));
    remove_files(&p);
}

#[test]
fn a_listener_beyond_the_services_limit_is_an_error_naming_the_wake_service() {
    let p = prefix("limit");
    {
        let node = IpcNode::new(&p, "wake_limit").unwrap();
        let qos = link_qos(&LinkConfig::default(), 50.0);
        let mut listeners = Vec::new();
        for _ in 0..qos.max_subscribers {
            listeners.push(node.wake_listener(SERVICE, &qos).unwrap());
        }
        let e = node.wake_listener(SERVICE, &qos).unwrap_err();
        assert!(
            matches!(
                e,
                IpcError::Port {
                    port: "listener",
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(e.to_string().contains(&wake_service_name(SERVICE)), "{e}");
        // The senders still work and reach every listener.
        let mut tx = node.sender::<OperatorCommand>(SERVICE, &qos).unwrap();
        tx.send(cmd(0)).unwrap();
        assert_eq!(tx.woken(), qos.max_subscribers as u64);
        for l in &listeners {
            assert_eq!(l.wait_ns(0).unwrap(), WaitOutcome::Sent);
        }
    }
    remove_files(&p);
}
