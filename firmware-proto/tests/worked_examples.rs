//! The worked example frames of `PROTOCOL.md`, byte for byte. If this test fails, the
//! document and the code disagree: fix whichever is wrong.

use firmware_proto::{
    encode_frame, Config, ForceSample, FrameDecoder, Header, Hello, Message, PositionCommand, Role,
    MAX_WIRE_FRAME_LEN,
};

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn check(name: &str, header: Header, message: Message, expected_hex: &str) {
    let mut out = [0u8; MAX_WIRE_FRAME_LEN];
    let n = encode_frame(&header, &message, &mut out).expect("example encodes");
    let got = hex(&out[..n]);
    eprintln!("{name}: {got}");
    assert_eq!(
        got, expected_hex,
        "{name}: PROTOCOL.md example differs from the encoder"
    );
    let mut d = FrameDecoder::new();
    let frames: Vec<_> = d.feed(&out[..n]).collect();
    assert_eq!(frames.len(), 1);
    let f = frames[0].expect("example decodes");
    assert_eq!((f.header, f.message), (header, message));
}

#[test]
fn host_hello() {
    check(
        "host hello",
        Header::new(0, 0),
        Message::Hello(Hello {
            role: Role::Host,
            protocol_version: 1,
            min_protocol_version: 1,
            software_version: [0, 1, 0],
            device_id: 0,
        }),
        HOST_HELLO,
    );
}

#[test]
fn device_hello() {
    check(
        "device hello",
        Header::new(0, 1_500),
        Message::Hello(Hello {
            role: Role::Device,
            protocol_version: 1,
            min_protocol_version: 1,
            software_version: [1, 2, 3],
            device_id: 0x0102_0304,
        }),
        DEVICE_HELLO,
    );
}

#[test]
fn force_sample() {
    check(
        "force sample",
        Header::new(42, 840_000),
        Message::ForceSample(ForceSample {
            f1_n: 12.5,
            f2_n: -3.0,
            status: 0,
        }),
        FORCE_SAMPLE,
    );
}

#[test]
fn position_command() {
    check(
        "position command",
        Header::new(300, 6_000_000),
        Message::PositionCommand(PositionCommand {
            p1: 0.5,
            p2: -0.25,
            flags: 0,
            echo_seq: 42,
            echo_t_us: 840_000,
            echo_hold_us: 12_000,
        }),
        POSITION_COMMAND,
    );
}

#[test]
fn heartbeat() {
    check(
        "heartbeat",
        Header::new(1, 1_000_000),
        Message::Heartbeat,
        HEARTBEAT,
    );
}

#[test]
fn default_config() {
    check(
        "config",
        Header::new(2, 0),
        Message::Config(Config::default()),
        CONFIG,
    );
}

const HOST_HELLO: &str =
    "00 02 01 01 01 01 01 01 01 01 01 01 01 01 01 01 03 01 01 02 01 01 05 b7 8b 30 b1 00";
const DEVICE_HELLO: &str =
    "00 02 01 01 01 01 03 dc 05 01 01 01 01 01 01 0f 01 01 01 01 02 03 84 86 88 08 7f fa cf dd 00";
const FORCE_SAMPLE: &str =
    "00 03 01 2a 01 01 04 40 d1 0c 01 01 01 01 02 01 01 03 48 41 01 03 40 c0 05 cb e3 3d f0 00";
const POSITION_COMMAND: &str = "00 04 01 2c 01 01 04 80 8d 5b 01 01 01 01 02 02 01 01 02 3f 01 03 80 be 0b 2a c0 a2 33 e0 5d d8 cd e5 6e 00";
const HEARTBEAT: &str = "00 03 01 01 01 01 04 40 42 0f 01 01 01 01 06 03 0d ec 9c 0b 00";
const CONFIG: &str = "00 03 01 02 01 01 01 01 01 01 01 01 01 01 03 05 32 01 03 c8 42 01 09 80 3f f4 03 f5 f3 d2 2b 00";
