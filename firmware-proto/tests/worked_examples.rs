//! The worked example frames of `PROTOCOL.md` (section 7), byte for byte, read from the document
//! itself (`include_str!`), so the specification and this test cannot drift apart. If a test
//! fails, the document and the code disagree: fix whichever is wrong.
//!
//! In the document each example is a paragraph starting with its bold title (`**Host Hello**,
//! seq 0, ...`) followed by a code block with one `raw :` line (header | message | CRC, the `|`
//! only for reading) and one `wire:` line; other lines of the block (the field annotations) are
//! ignored. For every example the encoder must produce the `wire:` bytes, and decoding the
//! `wire:` bytes must give the example's header and message with the `raw :` bytes un-stuffed.
//! A missing or malformed block fails the example's test with a message naming the example.

use firmware_proto::{
    encode_frame, Config, ForceSample, FrameDecoder, Header, Hello, Message, PositionCommand, Role,
    MAX_WIRE_FRAME_LEN,
};

/// The specification the examples are read from.
const PROTOCOL_MD: &str = include_str!("../PROTOCOL.md");

/// The heading of the worked-examples section in `PROTOCOL.md`.
const SECTION_HEADING: &str = "## 7. Worked examples";

/// The titles of the examples this file checks, in document order.
const CHECKED_TITLES: [&str; 6] = [
    "Host Hello",
    "Device Hello",
    "ForceSample",
    "PositionCommand",
    "Heartbeat",
    "Config",
];

/// One worked example's bytes as the document gives them.
#[derive(Debug, PartialEq)]
struct Example {
    /// The raw frame (header, message, CRC) before COBS stuffing.
    raw: Vec<u8>,
    /// The wire frame (delimiter, stuffed raw frame, delimiter).
    wire: Vec<u8>,
}

/// The text of the worked-examples section of `doc`: from its heading to the next `## ` heading.
fn section(doc: &str) -> Result<&str, String> {
    let start = doc
        .find(SECTION_HEADING)
        .ok_or_else(|| format!("no section \"{SECTION_HEADING}\""))?;
    let body = &doc[start + SECTION_HEADING.len()..];
    let end = body.find("\n## ").unwrap_or(body.len());
    Ok(&body[..end])
}

/// The titles of all examples in the section (lines starting with `**Title**`), in order.
fn titles(section: &str) -> Vec<&str> {
    section
        .lines()
        .filter_map(|line| line.strip_prefix("**")?.split_once("**"))
        .map(|(title, _)| title)
        .collect()
}

/// Parses the bytes after `key:` on a block line: two-digit hex bytes separated by spaces, with
/// `|` separators ignored.
fn parse_bytes(key: &str, text: &str) -> Result<Vec<u8>, String> {
    let bytes: Vec<u8> = text
        .split_whitespace()
        .filter(|token| *token != "|")
        .map(|token| match u8::from_str_radix(token, 16) {
            Ok(byte) if token.len() == 2 => Ok(byte),
            _ => Err(format!("`{key}:` line: \"{token}\" is not a hex byte")),
        })
        .collect::<Result<_, _>>()?;
    if bytes.is_empty() {
        return Err(format!("`{key}:` line has no bytes"));
    }
    Ok(bytes)
}

/// The example titled `title` in `doc`: the first code block after its title line (before the
/// next example's title), with exactly one `raw :` and one `wire:` line.
fn example(doc: &str, title: &str) -> Result<Example, String> {
    let section = section(doc)?;
    let marker = format!("**{title}**");
    let mut lines = section
        .lines()
        .skip_while(|line| !line.starts_with(&marker));
    if lines.next().is_none() {
        return Err("no paragraph starting with its bold title in section 7".into());
    }
    let mut lines = lines.skip_while(|line| line.trim() != "```" && !line.starts_with("**"));
    match lines.next() {
        Some(line) if line.trim() == "```" => {}
        _ => return Err("no code block after its title".into()),
    }
    let (mut raw, mut wire) = (None, None);
    let mut closed = false;
    for line in lines {
        if line.trim() == "```" {
            closed = true;
            break;
        }
        let Some((key, rest)) = line.split_once(':') else {
            continue;
        };
        let slot = match key.trim() {
            "raw" => &mut raw,
            "wire" => &mut wire,
            _ => continue,
        };
        if slot.is_some() {
            return Err(format!("more than one `{}:` line", key.trim()));
        }
        *slot = Some(parse_bytes(key.trim(), rest)?);
    }
    if !closed {
        return Err("its code block is not closed".into());
    }
    Ok(Example {
        raw: raw.ok_or("its code block has no `raw :` line")?,
        wire: wire.ok_or("its code block has no `wire:` line")?,
    })
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Checks the example titled `title` of `PROTOCOL.md` against `header` and `message`.
fn check(title: &str, header: Header, message: Message) {
    let doc = example(PROTOCOL_MD, title)
        .unwrap_or_else(|e| panic!("PROTOCOL.md worked example \"{title}\": {e}"));

    let mut out = [0u8; MAX_WIRE_FRAME_LEN];
    let n = encode_frame(&header, &message, &mut out)
        .unwrap_or_else(|e| panic!("worked example \"{title}\" does not encode: {e}"));
    assert_eq!(
        hex(&out[..n]),
        hex(&doc.wire),
        "worked example \"{title}\": the encoder's wire frame (left) differs from PROTOCOL.md's (right)"
    );

    let mut decoder = FrameDecoder::new();
    let frames: Vec<_> = decoder.feed(&doc.wire).collect();
    assert_eq!(
        frames.len(),
        1,
        "worked example \"{title}\": PROTOCOL.md's wire bytes hold {} frames, not one",
        frames.len()
    );
    let frame = frames[0].unwrap_or_else(|e| {
        panic!("worked example \"{title}\": PROTOCOL.md's wire bytes do not decode: {e}")
    });
    assert_eq!(
        (frame.header, frame.message),
        (header, message),
        "worked example \"{title}\": PROTOCOL.md's wire bytes decode to another frame"
    );
    assert_eq!(
        hex(decoder.last_raw()),
        hex(&doc.raw),
        "worked example \"{title}\": the un-stuffed wire frame (left) differs from PROTOCOL.md's raw line (right)"
    );
}

#[test]
fn host_hello() {
    check(
        "Host Hello",
        Header::new(0, 0),
        Message::Hello(Hello {
            role: Role::Host,
            protocol_version: 1,
            min_protocol_version: 1,
            software_version: [0, 1, 0],
            device_id: 0,
        }),
    );
}

#[test]
fn device_hello() {
    check(
        "Device Hello",
        Header::new(0, 1_500),
        Message::Hello(Hello {
            role: Role::Device,
            protocol_version: 1,
            min_protocol_version: 1,
            software_version: [1, 2, 3],
            device_id: 0x0102_0304,
        }),
    );
}

#[test]
fn force_sample() {
    check(
        "ForceSample",
        Header::new(42, 840_000),
        Message::ForceSample(ForceSample {
            f1_n: 12.5,
            f2_n: -3.0,
            status: 0,
        }),
    );
}

#[test]
fn position_command() {
    check(
        "PositionCommand",
        Header::new(300, 6_000_000),
        Message::PositionCommand(PositionCommand {
            p1: 0.5,
            p2: -0.25,
            flags: 0,
            echo_seq: 42,
            echo_t_us: 840_000,
            echo_hold_us: 12_000,
        }),
    );
}

#[test]
fn heartbeat() {
    check("Heartbeat", Header::new(1, 1_000_000), Message::Heartbeat);
}

#[test]
fn default_config() {
    check(
        "Config",
        Header::new(2, 0),
        Message::Config(Config::default()),
    );
}

#[test]
fn every_worked_example_in_the_document_is_checked() {
    let section = section(PROTOCOL_MD).unwrap_or_else(|e| panic!("PROTOCOL.md: {e}"));
    assert_eq!(
        titles(section),
        CHECKED_TITLES,
        "PROTOCOL.md's worked examples (left) and the ones this test checks (right) differ"
    );
}

#[test]
fn a_missing_or_malformed_block_is_reported() {
    let doc = |body: &str| format!("# Spec\n\n{SECTION_HEADING}\n\n{body}\n## 8. Next\n");
    let good = "**A**, seq 0:\n\n```\nraw : 01 | 02\n      ann\nwire: 00 03 01 02 00\n```\n";
    assert_eq!(
        example(&doc(good), "A"),
        Ok(Example {
            raw: vec![1, 2],
            wire: vec![0, 3, 1, 2, 0],
        })
    );
    let fails = |body: &str, title: &str, expected: &str| {
        let err = example(&doc(body), title).expect_err(body);
        assert!(err.contains(expected), "{body:?}: {err}");
    };
    fails(good, "B", "no paragraph");
    fails(
        "**A**, text\n\n**B**\n\n```\nwire: 00\n```\n",
        "A",
        "no code block",
    );
    fails("**A**\n\n```\nraw : 01\n```\n", "A", "no `wire:` line");
    fails("**A**\n\n```\nwire: 00\n```\n", "A", "no `raw :` line");
    fails(
        "**A**\n\n```\nraw : 01\nwire: 0g\n```\n",
        "A",
        "\"0g\" is not a hex byte",
    );
    fails(
        "**A**\n\n```\nraw : 01\nwire: 00\nwire: 00\n",
        "A",
        "more than one",
    );
    fails("**A**\n\n```\nraw : 01\nwire: 00\n", "A", "not closed");
    fails("**A**\n\n```\nraw :\nwire: 00\n```\n", "A", "has no bytes");
    assert!(section("# Spec\n").is_err());
}
