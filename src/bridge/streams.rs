//! Telemetry streams per peer: SET_MESSAGE_INTERVAL within bounds, REQUEST_MESSAGE, and the
//! messages each stream id is built from.

use super::*;

/// COMPONENT_INFORMATION (deprecated) and COMPONENT_METADATA, answered to REQUEST_MESSAGE.
const MSG_COMPONENT_INFORMATION: u32 = 395;
const MSG_COMPONENT_METADATA: u32 = 397;

pub(super) struct Stream {
    pub(super) id: u32,
    pub(super) interval_us: i64,
    pub(super) default_us: i64,
    pub(super) next_s: f64,
}

/// Largest MAVLink 2 message id (24 bits), as the f32 a command parameter carries.
const MAX_MESSAGE_ID: f32 = 16_777_215.0;

impl Stream {
    /// Whether the stream is due at vehicle time `now` (s); if so, its next time is set.
    fn take_due(&mut self, now: f64) -> bool {
        if self.interval_us <= 0 {
            return false;
        }
        let interval = self.interval_us as f64 * 1e-6;
        // Vehicle time starts again at a reboot: a schedule left ahead restarts now.
        if self.next_s > now + interval {
            self.next_s = now;
        }
        if now + 1e-9 < self.next_s {
            return false;
        }
        self.next_s = if self.next_s + interval < now {
            now + interval
        } else {
            self.next_s + interval
        };
        true
    }
}

impl Bridge {
    /// The tick's telemetry: each peer has its own rates; a message due for several peers is
    /// built once.
    pub(super) fn send_due_streams(&mut self) {
        if self.peers.is_empty() {
            return;
        }
        let t = *self.telemetry.borrow();
        let mut due: Vec<(u32, Vec<u32>)> = Vec::new();
        for (&peer, p) in self.peers.iter_mut() {
            let ids: Vec<u32> = p
                .streams
                .iter_mut()
                .filter_map(|s| s.take_due(t.time_s).then_some(s.id))
                .collect();
            if !ids.is_empty() {
                due.push((peer, ids));
            }
        }
        let mut built: HashMap<u32, Vec<Frame>> = HashMap::new();
        for (peer, ids) in due {
            for id in ids {
                if let std::collections::hash_map::Entry::Vacant(e) = built.entry(id) {
                    let msgs = self.stream(id, &t);
                    e.insert(msgs.iter().map(|m| self.frame(m)).collect());
                }
                if let (Some(p), Some(frames)) = (self.peers.get(&peer), built.get(&id)) {
                    for f in frames {
                        if p.out.try_send(f.clone()).is_err() {
                            self.stats.dropped_out += 1;
                        }
                    }
                }
            }
        }
    }

    /// SET_MESSAGE_INTERVAL for the asking peer's own streams: at most 200 Hz a message and
    /// [`LINK_STREAM_BUDGET_HZ`] in all; the heartbeat keeps its 1 Hz whatever is asked.
    pub(super) fn set_interval(
        &mut self,
        peer: u32,
        id: f32,
        interval: f32,
    ) -> (MavResult, Option<String>) {
        let id = id as u32;
        let Some(p) = self.peers.get_mut(&peer) else {
            return (MavResult::MAV_RESULT_FAILED, None);
        };
        let Some(k) = p.streams.iter().position(|s| s.id == id) else {
            return (MavResult::MAV_RESULT_UNSUPPORTED, None);
        };
        if !interval.is_finite() {
            return (MavResult::MAV_RESULT_DENIED, None);
        }
        if id == telemetry::MSG_HEARTBEAT && interval != 0.0 && interval != 1e6 {
            return (
                MavResult::MAV_RESULT_DENIED,
                Some("the heartbeat stays at 1 Hz".into()),
            );
        }
        let s = &p.streams[k];
        let us = if interval < 0.0 {
            -1
        } else if interval == 0.0 {
            s.default_us
        } else if (interval as i64) < MIN_STREAM_INTERVAL_US {
            return (
                MavResult::MAV_RESULT_DENIED,
                Some(format!(
                    "message {id}: interval {interval} us is below the {MIN_STREAM_INTERVAL_US} us this link is given"
                )),
            );
        } else {
            interval as i64
        };
        let rate = |us: i64| if us > 0 { 1e6 / us as f64 } else { 0.0 };
        let total: f64 = p
            .streams
            .iter()
            .enumerate()
            .map(|(j, s)| rate(if j == k { us } else { s.interval_us }))
            .sum();
        if total > LINK_STREAM_BUDGET_HZ {
            return (
                MavResult::MAV_RESULT_DENIED,
                Some(format!(
                    "message {id}: {total:.0} messages/s would exceed this link's {LINK_STREAM_BUDGET_HZ:.0}"
                )),
            );
        }
        let s = &mut p.streams[k];
        s.interval_us = us;
        s.next_s = 0.0;
        (MavResult::MAV_RESULT_ACCEPTED, None)
    }

    /// SET_MESSAGE_INTERVAL (param1 the message id, param2 the interval, us), answered with
    /// the reason of a refusal to the asker.
    pub(super) fn on_set_interval(&mut self, c: &Cmd) {
        let (result, why) = self.set_interval(c.from.peer, c.p[0], c.p[1]);
        self.ack(c.command, result, c.from);
        if let Some(why) = why {
            self.text_to(c.from.peer, Severity::Warning, &why);
        }
    }

    /// The message id a command carries in param1, if it is a whole number in `0..=max`;
    /// otherwise the command is DENIED (an invalid parameter) with a STATUSTEXT saying why,
    /// and None: cast as it came, NaN would be id 0, a HEARTBEAT.
    fn whole_message_id(&mut self, c: &Cmd, max: f32, command: &str) -> Option<u32> {
        let raw = c.p[0];
        if raw.is_finite() && (0.0..=max).contains(&raw) && raw.fract() == 0.0 {
            return Some(raw as u32);
        }
        self.ack(c.command, MavResult::MAV_RESULT_DENIED, c.from);
        self.text_to(
            c.from.peer,
            Severity::Warning,
            &format!("{command} refused: message id {raw} (a whole number 0..{max})"),
        );
        None
    }

    /// REQUEST_MESSAGE (param1 the id): as PX4, the message, then ACCEPTED; DENIED if there
    /// is nothing to send (GPS_RAW_INT with MAV_GPS_RAW 0). To the one who asked. An id that
    /// is not a whole number in 0..=16777215 (MAVLink 2's 24-bit ids: NaN, infinite,
    /// negative, a fraction) is DENIED with a STATUSTEXT (`whole_message_id`).
    pub(super) fn on_request_message(&mut self, c: &Cmd) {
        let Some(id) = self.whole_message_id(c, MAX_MESSAGE_ID, "REQUEST_MESSAGE") else {
            return;
        };
        let known = matches!(
            id,
            telemetry::MSG_AUTOPILOT_VERSION
                | telemetry::MSG_PROTOCOL_VERSION
                | MSG_COMPONENT_METADATA
                | MSG_COMPONENT_INFORMATION
        ) || telemetry::is_streamable(id);
        let result = if !known {
            MavResult::MAV_RESULT_UNSUPPORTED
        } else if self.send_once(id, c.from.peer) {
            MavResult::MAV_RESULT_ACCEPTED
        } else {
            MavResult::MAV_RESULT_DENIED
        };
        self.ack(c.command, result, c.from);
    }

    /// GET_MESSAGE_INTERVAL for the asking peer: MESSAGE_INTERVAL with its own stream's
    /// interval (-1 off; 0 for a message it cannot be streamed), then the acknowledgement, in
    /// PX4's order.
    pub(super) fn on_get_interval(&mut self, c: &Cmd) {
        let Some(id) = self.whole_message_id(c, f32::from(u16::MAX), "GET_MESSAGE_INTERVAL") else {
            return;
        };
        let interval_us = self
            .peers
            .get(&c.from.peer)
            .and_then(|p| p.streams.iter().find(|s| s.id == id))
            .map_or(0, |s| {
                if s.interval_us < 0 {
                    -1
                } else {
                    s.interval_us.clamp(1, i64::from(i32::MAX)) as i32
                }
            });
        let m = MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
            interval_us,
            message_id: id as u16,
        });
        self.send_to(c.from.peer, &m);
        self.ack(c.command, MavResult::MAV_RESULT_ACCEPTED, c.from);
    }

    /// A requested message, to the peer that asked.
    pub(super) fn send_once(&mut self, id: u32, peer: u32) -> bool {
        let t = *self.telemetry.borrow();
        let msgs = match id {
            telemetry::MSG_AUTOPILOT_VERSION => vec![self.builder.autopilot_version()],
            telemetry::MSG_PROTOCOL_VERSION => vec![self.builder.protocol_version()],
            // The general metadata file's CRC and URI (served by FTP, see component_metadata).
            MSG_COMPONENT_METADATA => vec![component_metadata::component_metadata(
                &self.store,
                (t.time_s * 1000.0) as u32,
            )],
            MSG_COMPONENT_INFORMATION => vec![component_metadata::component_information(
                &self.store,
                (t.time_s * 1000.0) as u32,
            )],
            _ if telemetry::is_streamable(id) => self.stream(id, &t),
            _ => return false,
        };
        if msgs.is_empty() {
            return false;
        }
        for m in &msgs {
            self.send_to(peer, m);
        }
        true
    }

    pub(super) fn stream(&mut self, id: u32, t: &Telemetry) -> Vec<MavMessage> {
        use telemetry::*;
        let msgs: Vec<MavMessage> = match id {
            MSG_HEARTBEAT => vec![self.builder.heartbeat(t)],
            MSG_SYS_STATUS => vec![self.builder.sys_status(t, &self.stats)],
            MSG_ATTITUDE => vec![self.builder.attitude(t)],
            MSG_LOCAL_POSITION_NED => vec![self.builder.local_position(t)],
            MSG_GLOBAL_POSITION_INT => vec![self.builder.global_position(t)],
            MSG_GPS_RAW_INT => self
                .builder
                .gps_raw(t, self.store.model().gps_raw)
                .into_iter()
                .collect(),
            MSG_HOME_POSITION => vec![self.builder.home_position(t)],
            MSG_GPS_GLOBAL_ORIGIN => vec![self.builder.gps_origin(t)],
            MSG_EXTENDED_SYS_STATE => vec![self.builder.extended_sys_state(t)],
            MSG_BATTERY_STATUS => vec![self.builder.battery(t)],
            MSG_ESC_INFO => vec![self.builder.esc_info(t, 0), self.builder.esc_info(t, 4)],
            MSG_ESC_STATUS => vec![self.builder.esc_status(t, 0), self.builder.esc_status(t, 4)],
            MSG_SERVO_OUTPUT_RAW => vec![self.builder.servo_output(t, self.cfg.max_speed_rad_s)],
            MSG_MISSION_CURRENT => vec![self.builder.mission_current(t)],
            MSG_VFR_HUD => vec![self.builder.vfr_hud(t, self.cfg.hover_speed_rad_s)],
            MSG_NAMED_VALUE_FLOAT => self.builder.named_values(t),
            _ => Vec::new(),
        };
        msgs
    }
}
