//! The wire protocol on its own (no QEMU): CRC, framing, resynchronisation and the fixed-size
//! messages.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use pwlctl_core::{Stage, StepError};
use pwlctl_pil::proto::{self, Bye, Event, Output, Parser};

fn frame(kind: u8, payload: &[u8]) -> Vec<u8> {
    let mut b = vec![0u8; payload.len() + proto::OVERHEAD];
    let n = proto::write_frame(kind, payload, &mut b).unwrap();
    b.truncate(n);
    b
}

fn feed(p: &mut Parser, bytes: &[u8]) -> Vec<Event> {
    bytes
        .iter()
        .map(|&b| p.push(b))
        .filter(|e| *e != Event::Pending)
        .collect()
}

#[test]
fn crc_matches_the_catalogue_check_value() {
    // CRC-16/CCITT-FALSE (a.k.a. CRC-16/IBM-3740): the check value over ASCII "123456789" is
    // 0x29B1 (Greg Cook's CRC catalogue); the empty message leaves the initial 0xFFFF.
    assert_eq!(proto::crc16(0xFFFF, b"123456789"), 0x29B1);
    assert_eq!(proto::crc16(0xFFFF, b""), 0xFFFF);
    // Incremental over a split equals one pass.
    assert_eq!(
        proto::crc16(proto::crc16(0xFFFF, b"1234"), b"56789"),
        0x29B1
    );
}

#[test]
fn frame_layout_is_as_documented() {
    let f = frame(0x02, &[1, 2, 3]);
    // sync, type, length 3 little-endian, payload, CRC over type+length+payload little-endian.
    assert_eq!(&f[..7], &[0xA5, 0x02, 3, 0, 1, 2, 3]);
    let crc = proto::crc16(0xFFFF, &[0x02, 3, 0, 1, 2, 3]);
    assert_eq!(&f[7..], &crc.to_le_bytes());
}

#[test]
fn frames_round_trip_and_the_parser_resynchronises() {
    let mut p = Parser::new();
    let payload: Vec<u8> = (0..=255u8).chain(0..=255u8).collect();
    // Garbage before the frame (no sync byte in it) is skipped.
    let mut bytes = vec![0x00, 0x13, 0x37];
    bytes.extend(frame(0x81, &payload));
    assert_eq!(feed(&mut p, &bytes), vec![Event::Frame(0x81)]);
    assert_eq!(p.payload(), payload.as_slice());
    // An empty payload.
    assert_eq!(feed(&mut p, &frame(0x03, &[])), vec![Event::Frame(0x03)]);
    assert!(p.payload().is_empty());
}

#[test]
fn a_corrupted_byte_is_detected_and_the_next_frame_still_arrives() {
    let mut p = Parser::new();
    let good = frame(0x02, &[9, 8, 7, 6]);
    // Every byte but the two length bytes (a corrupted length makes the parser wait for a
    // different number of bytes; the CRC catches that frame later).
    for i in (1..good.len()).filter(|i| *i != 2 && *i != 3) {
        let mut bad = good.clone();
        bad[i] ^= 0x10;
        let ev = feed(&mut p, &bad);
        assert_eq!(ev, vec![Event::BadCrc], "flipped byte {i}");
        assert_eq!(feed(&mut p, &good), vec![Event::Frame(0x02)]);
        assert_eq!(p.payload(), &[9, 8, 7, 6]);
    }
}

#[test]
fn an_over_long_frame_is_dropped() {
    let mut p = Parser::new();
    let len = (proto::MAX_PAYLOAD as u16 + 1).to_le_bytes();
    assert_eq!(
        feed(&mut p, &[0xA5, 0x01, len[0], len[1]]),
        vec![Event::TooLong]
    );
    assert_eq!(feed(&mut p, &frame(0x03, &[])), vec![Event::Frame(0x03)]);
    // The writer refuses it too, and a too-short output buffer.
    let big = vec![0u8; proto::MAX_PAYLOAD + 1];
    assert_eq!(proto::write_frame(1, &big, &mut vec![0u8; 4096]), None);
    assert_eq!(proto::write_frame(1, &[1, 2], &mut [0u8; 7]), None);
}

#[test]
fn outputs_round_trip() {
    let ok = Output {
        error: None,
        region: 1,
        ref_region: 0,
        stage: Stage::Mrac,
        handover: true,
        u: -12.625,
        u_pid: f32::MIN_POSITIVE,
        u_mrac: 3.0e-7,
        criterion: Some(0.0125),
        instructions: 0x00AB_CDEF,
    };
    let b = ok.encode();
    assert_eq!(b.len(), proto::OUTPUT_LEN);
    assert_eq!(Output::decode(&b).unwrap(), ok);
    let none = Output {
        criterion: None,
        stage: Stage::Pid,
        handover: false,
        ..ok
    };
    assert_eq!(Output::decode(&none.encode()).unwrap(), none);
    for e in [
        StepError::NonFiniteReference,
        StepError::NonFiniteState { index: 3 },
        StepError::StateOutsidePartition,
        StepError::ReferenceOutsidePartition,
        StepError::BadTimeStep,
        StepError::InputOutOfRange { index: None },
        StepError::InputOutOfRange { index: Some(1) },
        StepError::NonFiniteOutput,
        StepError::NonFiniteUpdate,
    ] {
        let o = Output {
            error: Some(e),
            ..none
        };
        assert_eq!(Output::decode(&o.encode()).unwrap().error, Some(e));
    }
    assert_eq!(
        Output::decode(&b[..proto::OUTPUT_LEN - 1]),
        Err(proto::DecodeError::Truncated)
    );
    let mut long = b.to_vec();
    long.push(0);
    assert_eq!(Output::decode(&long), Err(proto::DecodeError::Trailing));
    let mut bad = b;
    bad[0] = 9;
    assert!(Output::decode(&bad).is_err());
}

#[test]
fn bye_round_trips() {
    let b = Bye {
        stack_step: 2904,
        stack_config: 2740,
        stack_size: 63476,
        steps: 4001,
    };
    assert_eq!(Bye::decode(&b.encode()).unwrap(), b);
    assert_eq!(
        Bye::decode(&b.encode()[..15]),
        Err(proto::DecodeError::Truncated)
    );
}
