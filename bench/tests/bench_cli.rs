//! The `bench` binary's bad-option handling as a real process: an unknown bench name and
//! zero, negative or NaN durations fail fast with a clear message and a non-zero exit, before
//! any bench runs.

use std::process::Command;

fn bench(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_bench"))
        .args(args)
        .output()
        .expect("the bench binary starts");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn unknown_bench_name_exits_2_listing_the_benches() {
    let (code, err) = bench(&["ipcc", "--quick"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("unknown bench \"ipcc\""), "{err}");
    for name in ["ipc", "delay", "loop", "kernels", "e2e", "all"] {
        assert!(err.contains(name), "{name} missing from: {err}");
    }
    // nothing ran: no machine line, no table
    assert!(!err.contains("bench: ["), "{err}");
}

#[test]
fn bad_durations_exit_non_zero_naming_the_option() {
    for bad in ["0", "-1", "NaN", "inf", "1e9", "five"] {
        let (code, err) = bench(&["loop", "--duration-s", bad]);
        assert_eq!(code, 2, "--duration-s {bad}: {err}");
        assert!(err.contains("--duration-s"), "--duration-s {bad}: {err}");
        assert!(
            !err.contains("bench: ["),
            "ran despite --duration-s {bad}: {err}"
        );
    }
    let (_, err) = bench(&["loop", "--duration-s", "0"]);
    assert!(err.contains("positive number of seconds"), "{err}");
}

#[test]
fn a_missing_bench_name_is_an_error() {
    let (code, err) = bench(&[]);
    assert_ne!(code, 0, "{err}");
}
