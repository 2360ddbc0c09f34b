//! The DroneCAN (UAVCAN v0) CAN transport: the 29-bit CAN ID, the tail byte, the transfer CRC,
//! splitting a transfer into frames and reassembling frames into transfers.
//!
//! Everything here follows the DroneCAN specification, chapter 4.1 ("CAN bus transport layer"):
//! - CAN ID of a message frame: priority (5 bits, 28..24), message type ID (16 bits, 23..8),
//!   service-not-message = 0 (bit 7), source node ID 1..=127 (bits 6..0). An anonymous message
//!   has source node 0 and carries a 14-bit discriminator (23..10) and the 2 low bits of the
//!   type ID (9..8); a service frame has bit 7 set, the 8-bit service type ID (23..16),
//!   request-not-response (15) and the destination node (14..8).
//! - The last data byte of every frame is the tail byte: start of transfer (bit 7), end of
//!   transfer (6), toggle (5), transfer ID (4..0).
//! - A payload of up to 7 bytes goes in one frame. A longer one is prefixed with the transfer
//!   CRC (little-endian) and cut into frames of 7 payload bytes plus the tail byte, every frame
//!   but the last one full; the toggle bit starts at 0 and alternates.
//! - The transfer CRC is CRC-16-CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final
//!   XOR, check value 0x29B1) over the 64-bit data type signature, little-endian, then the
//!   payload.
//! - Reception keeps one state per transfer descriptor (here: source node and message type ID)
//!   and follows the specification's "state update in a non-redundant interface configuration"
//!   with its 2-second transfer ID timeout; the multi-frame CRC is checked on the last frame.

use std::collections::HashMap;

use crate::can::slcan::CanFrame;

/// Payload bytes of one classic CAN frame besides the tail byte.
pub const FRAME_PAYLOAD: usize = 7;
/// Transfer ID timeout of the specification, s.
pub const TRANSFER_ID_TIMEOUT_S: f64 = 2.0;

/// The decoded 29-bit CAN ID of a DroneCAN frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CanId {
    Message {
        priority: u8,
        data_type_id: u16,
        source_node: u8,
    },
    Anonymous {
        priority: u8,
        discriminator: u16,
        data_type_id_low: u8,
    },
    Service {
        priority: u8,
        service_type_id: u8,
        request: bool,
        destination_node: u8,
        source_node: u8,
    },
}

impl CanId {
    /// The CAN ID of a message frame (`priority` 0..=31, `source_node` 1..=127; higher bits are
    /// cut off).
    pub fn message(priority: u8, data_type_id: u16, source_node: u8) -> u32 {
        (u32::from(priority & 0x1F) << 24)
            | (u32::from(data_type_id) << 8)
            | u32::from(source_node & 0x7F)
    }

    pub fn from_raw(id: u32) -> Self {
        let priority = ((id >> 24) & 0x1F) as u8;
        let source_node = (id & 0x7F) as u8;
        if id & 0x80 != 0 {
            CanId::Service {
                priority,
                service_type_id: ((id >> 16) & 0xFF) as u8,
                request: id & 0x8000 != 0,
                destination_node: ((id >> 8) & 0x7F) as u8,
                source_node,
            }
        } else if source_node == 0 {
            CanId::Anonymous {
                priority,
                discriminator: ((id >> 10) & 0x3FFF) as u16,
                data_type_id_low: ((id >> 8) & 0x3) as u8,
            }
        } else {
            CanId::Message {
                priority,
                data_type_id: ((id >> 8) & 0xFFFF) as u16,
                source_node,
            }
        }
    }
}

/// The tail byte closing every frame's data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TailByte {
    pub start_of_transfer: bool,
    pub end_of_transfer: bool,
    pub toggle: bool,
    /// 0..=31.
    pub transfer_id: u8,
}

impl TailByte {
    pub fn from_byte(b: u8) -> Self {
        Self {
            start_of_transfer: b & 0x80 != 0,
            end_of_transfer: b & 0x40 != 0,
            toggle: b & 0x20 != 0,
            transfer_id: b & 0x1F,
        }
    }

    pub fn to_byte(self) -> u8 {
        (u8::from(self.start_of_transfer) << 7)
            | (u8::from(self.end_of_transfer) << 6)
            | (u8::from(self.toggle) << 5)
            | (self.transfer_id & 0x1F)
    }
}

/// CRC-16-CCITT-FALSE: continues `crc` over `bytes` (start from 0xFFFF).
pub fn crc16_ccitt_false(mut crc: u16, bytes: &[u8]) -> u16 {
    for &b in bytes {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// The transfer CRC of a multi-frame transfer.
pub fn transfer_crc(data_type_signature: u64, payload: &[u8]) -> u16 {
    let seeded = crc16_ccitt_false(0xFFFF, &data_type_signature.to_le_bytes());
    crc16_ccitt_false(seeded, payload)
}

/// Splits a message transfer into its CAN frames.
pub fn encode_message(
    priority: u8,
    data_type_id: u16,
    source_node: u8,
    transfer_id: u8,
    data_type_signature: u64,
    payload: &[u8],
) -> Vec<CanFrame> {
    let id = CanId::message(priority, data_type_id, source_node);
    let mut tail = TailByte {
        start_of_transfer: true,
        end_of_transfer: false,
        toggle: false,
        transfer_id: transfer_id & 0x1F,
    };
    let frame = |chunk: &[u8], tail: TailByte| {
        let mut data = [0u8; 8];
        data[..chunk.len()].copy_from_slice(chunk);
        data[chunk.len()] = tail.to_byte();
        // the id is masked to 29 bits and the chunk is at most 7 bytes
        CanFrame::new(id, &data[..=chunk.len()]).expect("DroneCAN frame within CAN limits")
    };
    if payload.len() <= FRAME_PAYLOAD {
        tail.end_of_transfer = true;
        return vec![frame(payload, tail)];
    }
    let crc = transfer_crc(data_type_signature, payload);
    let mut stream = Vec::with_capacity(payload.len() + 2);
    stream.extend_from_slice(&crc.to_le_bytes());
    stream.extend_from_slice(payload);
    let chunks: Vec<&[u8]> = stream.chunks(FRAME_PAYLOAD).collect();
    let last = chunks.len() - 1;
    let mut frames = Vec::with_capacity(chunks.len());
    for (i, chunk) in chunks.into_iter().enumerate() {
        tail.start_of_transfer = i == 0;
        tail.end_of_transfer = i == last;
        tail.toggle = i % 2 == 1;
        frames.push(frame(chunk, tail));
    }
    frames
}

/// A received message transfer.
#[derive(Debug, Clone, PartialEq)]
pub struct Transfer {
    pub priority: u8,
    pub data_type_id: u16,
    pub source_node: u8,
    pub transfer_id: u8,
    /// The payload, without the transfer CRC.
    pub payload: Vec<u8>,
    /// Local time the first frame arrived, s.
    pub timestamp_s: f64,
}

/// What the receiver has dropped, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RxStats {
    /// Frames accepted into a transfer.
    pub frames: u64,
    /// Complete transfers delivered.
    pub transfers: u64,
    /// Frames of other data types, service or anonymous frames.
    pub ignored: u64,
    /// Frames whose transfer's start was missed.
    pub missed_start: u64,
    /// Frames with an unexpected toggle bit (duplicates, reordered or lost frames).
    pub toggle_errors: u64,
    /// Frames with an unexpected transfer ID.
    pub transfer_id_errors: u64,
    /// Multi-frame transfers whose CRC did not match.
    pub crc_errors: u64,
    /// Empty frames, short non-final frames, oversized or too short transfers.
    pub malformed: u64,
}

#[derive(Debug, Clone, Copy)]
struct Subscription {
    signature: u64,
    max_payload: usize,
}

#[derive(Debug, Clone, Default)]
struct RxState {
    transfer_id: u8,
    toggle: bool,
    timestamp_s: f64,
    payload: Vec<u8>,
}

/// Reassembles the message transfers of the subscribed data types.
#[derive(Debug, Clone, Default)]
pub struct Receiver {
    subscriptions: HashMap<u16, Subscription>,
    states: HashMap<(u8, u16), RxState>,
    stats: RxStats,
}

impl Receiver {
    pub fn new() -> Self {
        Self::default()
    }

    /// Accepts messages of `data_type_id`, checked with its signature, of at most `max_payload`
    /// bytes (the longest encoding of the type).
    pub fn subscribe(&mut self, data_type_id: u16, data_type_signature: u64, max_payload: usize) {
        self.subscriptions.insert(
            data_type_id,
            Subscription {
                signature: data_type_signature,
                max_payload,
            },
        );
    }

    pub fn stats(&self) -> RxStats {
        self.stats
    }

    /// Takes one frame received at `now_s`; returns the transfer it completes, if any.
    pub fn accept(&mut self, frame: &CanFrame, now_s: f64) -> Option<Transfer> {
        let f = self.message_frame(frame)?;
        let tail = f.tail;
        let key = (f.source_node, f.data_type_id);
        let fresh = !self.states.contains_key(&key);
        let state = self.states.entry(key).or_default();
        if !follow_transfer(state, &mut self.stats, tail, fresh, now_s) {
            return None;
        }
        let single = tail.start_of_transfer && tail.end_of_transfer;
        if !append_frame(state, &mut self.stats, tail, f.data, f.sub.max_payload) {
            return None;
        }
        if !tail.end_of_transfer {
            return None;
        }

        let assembled = std::mem::take(&mut state.payload);
        let transfer_id = state.transfer_id;
        let timestamp_s = state.timestamp_s;
        restart(state);
        let payload = self.checked_payload(f.sub, assembled, single)?;
        self.stats.transfers += 1;
        Some(Transfer {
            priority: f.priority,
            data_type_id: f.data_type_id,
            source_node: f.source_node,
            transfer_id,
            payload,
            timestamp_s,
        })
    }

    /// The ID fields, tail byte and data of a frame of a subscribed message type, with its
    /// subscription; `None` (counted malformed, or ignored) for anything else.
    fn message_frame<'a>(&mut self, frame: &'a CanFrame) -> Option<MessageFrame<'a>> {
        let (&tail_byte, data) = match frame.data().split_last() {
            Some(split) => split,
            None => {
                self.stats.malformed += 1;
                return None;
            }
        };
        let (priority, data_type_id, source_node) = match CanId::from_raw(frame.id()) {
            CanId::Message {
                priority,
                data_type_id,
                source_node,
            } => (priority, data_type_id, source_node),
            _ => {
                self.stats.ignored += 1;
                return None;
            }
        };
        let Some(sub) = self.subscriptions.get(&data_type_id).copied() else {
            self.stats.ignored += 1;
            return None;
        };
        Some(MessageFrame {
            priority,
            data_type_id,
            source_node,
            tail: TailByte::from_byte(tail_byte),
            data,
            sub,
        })
    }

    /// The payload of a finished transfer, a multi-frame one's CRC checked and taken off; `None`
    /// (counted) when it is too short, its CRC does not match or it outgrows its type.
    fn checked_payload(
        &mut self,
        sub: Subscription,
        assembled: Vec<u8>,
        single: bool,
    ) -> Option<Vec<u8>> {
        let payload = if single {
            assembled
        } else {
            // The CRC and at least one payload byte.
            if assembled.len() < 3 {
                self.stats.malformed += 1;
                return None;
            }
            let received = u16::from_le_bytes([assembled[0], assembled[1]]);
            let body = assembled[2..].to_vec();
            if transfer_crc(sub.signature, &body) != received {
                self.stats.crc_errors += 1;
                return None;
            }
            body
        };
        if payload.len() > sub.max_payload {
            self.stats.malformed += 1;
            return None;
        }
        Some(payload)
    }
}

/// A frame of a subscribed message type, taken apart.
struct MessageFrame<'a> {
    priority: u8,
    data_type_id: u16,
    source_node: u8,
    tail: TailByte,
    /// The frame's data without the tail byte.
    data: &'a [u8],
    sub: Subscription,
}

/// The specification's state update for a frame with `tail` (`fresh`: the first of its
/// descriptor): starts over on a new transfer ID or after the timeout, and drops (and counts)
/// a frame out of sequence; whether the frame belongs to the transfer in progress.
fn follow_transfer(
    state: &mut RxState,
    stats: &mut RxStats,
    tail: TailByte,
    fresh: bool,
    now_s: f64,
) -> bool {
    let timed_out = now_s - state.timestamp_s > TRANSFER_ID_TIMEOUT_S;
    let not_previous = forward_distance(tail.transfer_id, state.transfer_id) > 1;
    if fresh || timed_out || (tail.start_of_transfer && not_previous) {
        state.transfer_id = tail.transfer_id;
        state.payload.clear();
        state.toggle = false;
        if fresh {
            state.timestamp_s = now_s;
        }
        if !tail.start_of_transfer {
            state.transfer_id = (tail.transfer_id + 1) & 0x1F;
            stats.missed_start += 1;
            return false;
        }
    }
    if tail.toggle != state.toggle {
        stats.toggle_errors += 1;
        return false;
    }
    if tail.transfer_id != state.transfer_id {
        stats.transfer_id_errors += 1;
        return false;
    }
    if tail.start_of_transfer {
        state.timestamp_s = now_s;
        state.payload.clear();
    }
    true
}

/// Appends a frame's `data` to the transfer in progress; a short non-final frame, or a
/// transfer outgrowing `max_payload` (and its CRC), is counted malformed and the transfer
/// dropped instead. Whether it was appended.
fn append_frame(
    state: &mut RxState,
    stats: &mut RxStats,
    tail: TailByte,
    data: &[u8],
    max_payload: usize,
) -> bool {
    // Every frame of a multi-frame transfer but the last is full; no transfer outgrows its
    // type (its CRC included).
    if (!tail.end_of_transfer && data.len() != FRAME_PAYLOAD)
        || state.payload.len() + data.len() > max_payload + 2
    {
        stats.malformed += 1;
        restart(state);
        return false;
    }
    state.payload.extend_from_slice(data);
    state.toggle = !state.toggle;
    stats.frames += 1;
    true
}

/// After a finished (or abandoned) transfer: expect the next transfer ID from its first frame.
fn restart(state: &mut RxState) {
    state.transfer_id = (state.transfer_id + 1) & 0x1F;
    state.toggle = false;
    state.payload.clear();
}

/// Transfer ID forward distance from `a` to `b` (spec 4.1, "Transfer ID comparison").
pub fn forward_distance(a: u8, b: u8) -> u8 {
    b.wrapping_sub(a) & 0x1F
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::can::slcan::{Decoder, Line};

    /// Test frames in SLCAN form, as the reference implementation produced them: pydronecan
    /// 1.0.27 (`dronecan.transport.Transfer(...).to_frames()`) with the DSDL repository at
    /// commit b4653c7, each printed as `T%08X%d%s`. The payload values are given beside them.
    /// uavcan.equipment.esc.RawCommand, node 10, transfer 3, priority 8,
    /// cmd = [0, 1, -1, 8191, -8192, 4096, 100, 2000]:
    pub const RAW_8: [&str; 3] = [
        "T0804060A887EC0000040FFF83",
        "T0804060A8FFDF008001064023",
        "T0804060A3340743",
    ];
    /// RawCommand, node 10, transfer 0, priority 8, cmd = [1000, -1000].
    pub const RAW_2: &str = "T0804060A5E80C63C0C0";
    /// RawCommand, node 10, transfer 31, priority 8, cmd = [8191].
    pub const RAW_1: &str = "T0804060A3FF7CDF";
    /// RawCommand, node 10, transfer 5, priority 8, cmd = [1, 2, 3, 4] (7 bytes: one frame).
    pub const RAW_4: &str = "T0804060A801000800300100C5";
    /// uavcan.equipment.esc.Status, node 20, transfer 9, priority 16: error_count 7, voltage
    /// 16.5, current 12.25, temperature 310.0, rpm 5400, power_rating_pct 42, esc_index 3.
    pub const STATUS: [&str; 3] = [
        "T10040A1485E6C070000002089",
        "T10040A1484C204AD85C181529",
        "T10040A143150C49",
    ];
    /// Status, node 127, transfer 31, priority 16: error_count 0xDEADBEEF, voltage NaN, current
    /// -2.5, temperature NaN, rpm -131072, power_rating_pct 127, esc_index 31.
    pub const STATUS_LIMITS: [&str; 3] = [
        "T10040A7F8C550EFBEADDEFF9F",
        "T10040A7F87F00C1FF7F00003F",
        "T10040A7F3BFFC5F",
    ];
    /// uavcan.protocol.NodeStatus, node 100, transfer 4, priority 16: uptime 1234 s, health OK,
    /// mode OPERATIONAL, sub_mode 0, vendor code 0.
    pub const NODE_STATUS: &str = "T100155648D2040000000000C4";
    /// NodeStatus, node 1, transfer 17, priority 31: uptime 0x01020304, health 2, mode 3,
    /// sub_mode 5, vendor code 0xABCD.
    pub const NODE_STATUS_2: &str = "T1F0155018040302019DCDABD1";

    /// Signatures (see esc.rs for where they come from).
    pub const RAW_SIG: u64 = 0x217F_5C87_D7EC_951D;
    pub const STATUS_SIG: u64 = 0xA9AF_28AE_A2FB_B254;
    pub const NODE_STATUS_SIG: u64 = 0x0F08_68D0_C1A7_C6F1;

    pub fn frame_of(line: &str) -> CanFrame {
        let mut d = Decoder::new();
        let mut out = Vec::new();
        d.feed(line.as_bytes(), &mut out);
        d.feed(b"\r", &mut out);
        match out.as_slice() {
            [Line::Frame(f)] => *f,
            other => panic!("{line} decoded to {other:?}"),
        }
    }

    fn line_of(frame: &CanFrame) -> String {
        let mut out = Vec::new();
        crate::can::slcan::encode_frame(frame, &mut out);
        out.pop();
        String::from_utf8(out).unwrap()
    }

    fn hex(s: &str) -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
            .collect()
    }

    #[test]
    fn crc_check_value() {
        // The specification's check value (and the catalogue's for CRC-16/CCITT-FALSE).
        assert_eq!(crc16_ccitt_false(0xFFFF, b"123456789"), 0x29B1);
        assert_eq!(crc16_ccitt_false(0xFFFF, b""), 0xFFFF);
    }

    #[test]
    fn transfer_crc_seeds_match_the_reference() {
        // pydronecan's `base_crc` of each type: crc16_from_bytes(struct.pack("<Q", signature)).
        assert_eq!(transfer_crc(RAW_SIG, &[]), 0xE4B8);
        assert_eq!(transfer_crc(STATUS_SIG, &[]), 0x1591);
        assert_eq!(transfer_crc(NODE_STATUS_SIG, &[]), 0xBE5F);
        // And the CRCs the reference put in front of its multi-frame transfers.
        assert_eq!(
            transfer_crc(RAW_SIG, &hex("0000040fffffdf00800106403407")),
            0xEC87
        );
        assert_eq!(
            transfer_crc(STATUS_SIG, &hex("07000000204c204ad85c1815150c")),
            0x6C5E
        );
    }

    #[test]
    fn can_id_layout() {
        // RawCommand (1030 = 0x406) from node 10 at priority 8.
        assert_eq!(CanId::message(8, 1030, 10), 0x0804_060A);
        assert_eq!(
            CanId::from_raw(0x0804_060A),
            CanId::Message {
                priority: 8,
                data_type_id: 1030,
                source_node: 10
            }
        );
        // NodeStatus (341 = 0x155) from node 100 at priority 16.
        assert_eq!(CanId::message(16, 341, 100), 0x1001_5564);
        assert_eq!(CanId::message(31, 0xFFFF, 127), 0x1FFF_FF7F);
        // Service request: priority 30, type 1 (GetNodeInfo), to node 42 from node 100.
        let service = (30 << 24) | (1 << 16) | (1 << 15) | (42 << 8) | 0x80 | 100;
        assert_eq!(
            CanId::from_raw(service),
            CanId::Service {
                priority: 30,
                service_type_id: 1,
                request: true,
                destination_node: 42,
                source_node: 100
            }
        );
        // Anonymous: source 0, discriminator 0x2AAA, low type bits 1 (allocation, id 1).
        let anonymous = (24 << 24) | (0x2AAA << 10) | (1 << 8);
        assert_eq!(
            CanId::from_raw(anonymous),
            CanId::Anonymous {
                priority: 24,
                discriminator: 0x2AAA,
                data_type_id_low: 1
            }
        );
    }

    #[test]
    fn tail_bytes() {
        let t = TailByte::from_byte(0xC4);
        assert_eq!(
            t,
            TailByte {
                start_of_transfer: true,
                end_of_transfer: true,
                toggle: false,
                transfer_id: 4
            }
        );
        assert_eq!(t.to_byte(), 0xC4);
        for b in 0..=255u8 {
            assert_eq!(TailByte::from_byte(b).to_byte(), b);
        }
        // The three frames of RAW_8: start, toggle, end; transfer 3.
        let tails: Vec<u8> = RAW_8
            .iter()
            .map(|l| *frame_of(l).data().last().unwrap())
            .collect();
        assert_eq!(tails, vec![0x83, 0x23, 0x43]);
    }

    #[test]
    fn single_frame_transfer_matches_the_reference() {
        let frames = encode_message(16, 341, 100, 4, NODE_STATUS_SIG, &hex("d2040000000000"));
        assert_eq!(frames.len(), 1);
        assert_eq!(line_of(&frames[0]), NODE_STATUS);
        let frames = encode_message(8, 1030, 10, 31, RAW_SIG, &hex("ff7c"));
        assert_eq!(line_of(&frames[0]), RAW_1);
    }

    #[test]
    fn multi_frame_transfer_matches_the_reference() {
        let frames = encode_message(
            8,
            1030,
            10,
            3,
            RAW_SIG,
            &hex("0000040fffffdf00800106403407"),
        );
        let lines: Vec<String> = frames.iter().map(line_of).collect();
        assert_eq!(lines, RAW_8);
        let frames = encode_message(
            16,
            1034,
            20,
            9,
            STATUS_SIG,
            &hex("07000000204c204ad85c1815150c"),
        );
        let lines: Vec<String> = frames.iter().map(line_of).collect();
        assert_eq!(lines, STATUS);
    }

    fn receiver() -> Receiver {
        let mut r = Receiver::new();
        r.subscribe(1030, RAW_SIG, 35);
        r.subscribe(1034, STATUS_SIG, 14);
        r.subscribe(341, NODE_STATUS_SIG, 7);
        r
    }

    fn feed(r: &mut Receiver, lines: &[&str], t: f64) -> Vec<Transfer> {
        lines
            .iter()
            .filter_map(|l| r.accept(&frame_of(l), t))
            .collect()
    }

    #[test]
    fn reassembles_reference_transfers() {
        let mut r = receiver();
        let got = feed(&mut r, &STATUS, 1.0);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].payload, hex("07000000204c204ad85c1815150c"));
        assert_eq!(
            (
                got[0].source_node,
                got[0].data_type_id,
                got[0].transfer_id,
                got[0].priority
            ),
            (20, 1034, 9, 16)
        );
        let got = feed(&mut r, &STATUS_LIMITS, 1.0);
        assert_eq!(got[0].payload, hex("efbeaddeff7f00c1ff7f0000bffc"));
        assert_eq!((got[0].source_node, got[0].transfer_id), (127, 31));
        let got = feed(&mut r, &RAW_8, 1.0);
        assert_eq!(got[0].payload, hex("0000040fffffdf00800106403407"));
        let got = feed(&mut r, &[NODE_STATUS, NODE_STATUS_2, RAW_2, RAW_4], 1.0);
        assert_eq!(got.len(), 4);
        assert_eq!(got[1].payload, hex("040302019dcdab"));
        assert_eq!(r.stats().crc_errors + r.stats().toggle_errors, 0);
    }

    #[test]
    fn a_duplicated_frame_is_dropped_by_its_toggle() {
        let mut r = receiver();
        let got = feed(
            &mut r,
            &[STATUS[0], STATUS[0], STATUS[1], STATUS[1], STATUS[2]],
            1.0,
        );
        assert_eq!(got.len(), 1, "the duplicates do not spoil the transfer");
        assert_eq!(r.stats().toggle_errors, 2);
    }

    #[test]
    fn reordered_frames_lose_the_transfer_not_the_next_one() {
        let mut r = receiver();
        let got = feed(&mut r, &[STATUS[0], STATUS[2], STATUS[1]], 1.0);
        assert!(got.is_empty());
        assert_eq!(r.stats().toggle_errors, 1);
        // The next transfer (same frames with transfer ID 10) arrives whole.
        let next = encode_message(
            16,
            1034,
            20,
            10,
            STATUS_SIG,
            &hex("07000000204c204ad85c1815150c"),
        );
        let got: Vec<Transfer> = next.iter().filter_map(|f| r.accept(f, 1.1)).collect();
        assert_eq!(got.len(), 1);
    }

    #[test]
    fn a_missing_middle_frame_is_caught() {
        // Frames 0 and 2 have the same toggle bit, so frame 2 after frame 0 is refused.
        let mut r = receiver();
        assert!(feed(&mut r, &[STATUS[0], STATUS[2]], 1.0).is_empty());
        assert_eq!(r.stats().toggle_errors, 1);
        // In a 4-frame transfer, losing frames 1 and 2 leaves a toggle-consistent sequence:
        // the CRC catches it.
        let payload: Vec<u8> = (0..24).collect();
        let frames = encode_message(8, 1030, 10, 7, RAW_SIG, &payload);
        assert_eq!(frames.len(), 4);
        let mut r = receiver();
        assert!(r.accept(&frames[0], 1.0).is_none());
        assert!(r.accept(&frames[3], 1.0).is_none());
        assert_eq!(r.stats().crc_errors, 1);
    }

    #[test]
    fn a_missed_start_is_ignored_until_the_next_transfer() {
        let mut r = receiver();
        assert!(feed(&mut r, &[STATUS[1], STATUS[2]], 1.0).is_empty());
        assert_eq!(r.stats().missed_start, 1);
        assert_eq!(
            r.stats().transfer_id_errors,
            1,
            "the end of the missed transfer"
        );
        // The source's next transfer (ID 10) is taken whole.
        let next = encode_message(
            16,
            1034,
            20,
            10,
            STATUS_SIG,
            &hex("07000000204c204ad85c1815150c"),
        );
        let got: Vec<Transfer> = next.iter().filter_map(|f| r.accept(f, 1.1)).collect();
        assert_eq!(got.len(), 1);
    }

    #[test]
    fn wrong_crc_is_refused() {
        let mut r = receiver();
        let mut second = frame_of(STATUS[1]).data().to_vec();
        second[0] ^= 0x01; // one payload bit flipped
        let corrupt = CanFrame::new(frame_of(STATUS[1]).id(), &second).unwrap();
        assert!(r.accept(&frame_of(STATUS[0]), 1.0).is_none());
        assert!(r.accept(&corrupt, 1.0).is_none());
        assert!(r.accept(&frame_of(STATUS[2]), 1.0).is_none());
        assert_eq!(r.stats().crc_errors, 1);
        assert_eq!(r.stats().transfers, 0);
        // The same transfer signed as another type does not pass either.
        let mut r = Receiver::new();
        r.subscribe(1034, RAW_SIG, 14);
        assert!(feed(&mut r, &STATUS, 1.0).is_empty());
        assert_eq!(r.stats().crc_errors, 1);
    }

    #[test]
    fn transfer_id_and_frame_shape_errors() {
        let mut r = receiver();
        // A middle frame from another transfer ID (toggle right, ID wrong).
        let other = encode_message(
            16,
            1034,
            20,
            12,
            STATUS_SIG,
            &hex("07000000204c204ad85c1815150c"),
        );
        assert!(r.accept(&frame_of(STATUS[0]), 1.0).is_none());
        assert!(r.accept(&other[1], 1.0).is_none());
        assert_eq!(r.stats().transfer_id_errors, 1);
        // A short non-final frame.
        let mut r = receiver();
        let short = CanFrame::new(frame_of(STATUS[0]).id(), &[0x5E, 0x6C, 0x07, 0x89]).unwrap();
        assert!(r.accept(&short, 1.0).is_none());
        assert_eq!(r.stats().malformed, 1);
        // An empty frame and frames nobody subscribed to.
        assert!(r
            .accept(&CanFrame::new(0x0804_060A, &[]).unwrap(), 1.0)
            .is_none());
        assert!(r
            .accept(
                &CanFrame::new(CanId::message(16, 1063, 5), &[0xC0]).unwrap(),
                1.0
            )
            .is_none());
        assert!(r
            .accept(&CanFrame::new(0x80 | 5, &[0xC0]).unwrap(), 1.0)
            .is_none());
        assert_eq!(r.stats().malformed, 2);
        assert_eq!(r.stats().ignored, 2);
        // A transfer longer than its type allows.
        let long = encode_message(16, 1034, 20, 0, STATUS_SIG, &[0; 21]);
        let mut r = receiver();
        assert!(long.iter().all(|f| r.accept(f, 1.0).is_none()));
        assert!(r.stats().malformed >= 1);
    }

    #[test]
    fn an_interrupted_transfer_gives_way_to_a_new_one() {
        // Start of transfer 9 then the source restarts with transfer 20: the spec restarts the
        // state on a first frame whose ID is not the previous one.
        let mut r = receiver();
        assert!(r.accept(&frame_of(STATUS[0]), 1.0).is_none());
        let restart = encode_message(
            16,
            1034,
            20,
            20,
            STATUS_SIG,
            &hex("07000000204c204ad85c1815150c"),
        );
        let got: Vec<Transfer> = restart.iter().filter_map(|f| r.accept(f, 1.2)).collect();
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].transfer_id, 20);
        assert_eq!(got[0].timestamp_s, 1.2);
    }

    #[test]
    fn transfer_id_timeout() {
        // Same transfer ID as the last one (a source that rebooted): refused within 2 s, taken
        // after the timeout.
        let mut r = receiver();
        assert_eq!(feed(&mut r, &[NODE_STATUS], 1.0).len(), 1);
        assert!(feed(&mut r, &[NODE_STATUS], 2.0).is_empty());
        assert_eq!(feed(&mut r, &[NODE_STATUS], 3.5).len(), 1);
        // A transfer left half-done (ID 9) is dropped after the timeout: then even a transfer
        // with the ID before it (8, refused as a duplicate within 2 s) is taken.
        let older = encode_message(
            16,
            1034,
            20,
            8,
            STATUS_SIG,
            &hex("07000000204c204ad85c1815150c"),
        );
        assert!(r.accept(&frame_of(STATUS[0]), 10.0).is_none());
        let mut early = r.clone();
        assert!(older.iter().all(|f| early.accept(f, 11.0).is_none()));
        let got: Vec<Transfer> = older.iter().filter_map(|f| r.accept(f, 12.5)).collect();
        assert_eq!(got.len(), 1);
    }

    #[test]
    fn sources_are_reassembled_apart() {
        // Two ESCs' Status transfers interleaved frame by frame.
        let a = encode_message(
            16,
            1034,
            20,
            1,
            STATUS_SIG,
            &hex("07000000204c204ad85c1815150c"),
        );
        let b = encode_message(
            16,
            1034,
            21,
            1,
            STATUS_SIG,
            &hex("efbeaddeff7f00c1ff7f0000bffc"),
        );
        let mut r = receiver();
        let mut got = Vec::new();
        for (fa, fb) in a.iter().zip(&b) {
            got.extend(r.accept(fa, 1.0));
            got.extend(r.accept(fb, 1.0));
        }
        assert_eq!(got.len(), 2);
        assert_eq!((got[0].source_node, got[1].source_node), (20, 21));
    }

    #[test]
    fn forward_distances_of_the_spec() {
        assert_eq!(forward_distance(0, 0), 0);
        assert_eq!(forward_distance(0, 5), 5);
        assert_eq!(forward_distance(0, 7), 7);
        assert_eq!(forward_distance(31, 30), 31);
        assert_eq!(forward_distance(31, 0), 1);
    }
}
