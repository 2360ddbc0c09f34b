//! COMMAND_LONG / COMMAND_INT: what each command does, its acknowledgement, and the replies of
//! the control loop to the requests made for it.

use super::*;

pub(super) const CMD_FORCE_MAGIC: f32 = 21196.0;
pub(super) const FAILURE_UNIT_MOTOR: u32 = 101;
pub(super) const FAILURE_UNIT_ESC: u32 = 106;
pub(super) const FAILURE_TYPE_OK: u32 = 0;
pub(super) const FAILURE_TYPE_OFF: u32 = 1;
pub(super) const FAILURE_TYPE_SLOW: u32 = 5;

/// Arguments of a COMMAND_LONG or COMMAND_INT.
pub(super) struct Cmd {
    pub(super) command: MavCmd,
    pub(super) p: [f32; 7],
    /// COMMAND_INT: frame and x, y as integers.
    pub(super) int: Option<(u32, i32, i32)>,
    pub(super) from: Origin,
}

impl Bridge {
    /// COMMAND_ACK for a command id this dialect does not know: the frame is built with a
    /// known id and the id patched in (the checksum recomputed).
    pub(super) fn ack_raw(&mut self, command: u16, result: MavResult, target: Origin) {
        let ack = COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            result,
            progress: 0,
            result_param2: 0,
            target_system: target.sys,
            target_component: target.comp,
        };
        let mut raw = self.serialized(&MavMessage::COMMAND_ACK(ack));
        // STX (1) + header (9): the payload starts at byte 10; the command id is its first u16.
        let buf = raw.as_mut_slice();
        buf[10..12].copy_from_slice(&command.to_le_bytes());
        let n = 10 + usize::from(buf[1]);
        let crc = mavlink::calculate_crc(
            &buf[1..n],
            <COMMAND_ACK_DATA as mavlink::MessageData>::EXTRA_CRC,
        );
        buf[n..n + 2].copy_from_slice(&crc.to_le_bytes());
        // The signature covers the checksum: signed after the patch.
        let frame = self.finished(raw);
        if let Some(p) = self.peers.get(&target.peer) {
            if p.out.try_send(frame).is_err() {
                self.stats.dropped_out += 1;
            }
        }
    }

    /// A frame the dialect could not decode: ignored, except that a command with an id this
    /// dialect does not know still gets its answer.
    pub(super) fn on_undecoded(&mut self, f: &InFrame, e: &str) {
        self.ignored += 1;
        if !((f.message_id == 75 || f.message_id == 76) && f.payload.len() > 28) {
            tracing::debug!(
                id = f.message_id,
                from = f.system_id,
                "message ignored: {e}"
            );
            return;
        }
        let mut p = [0u8; 35];
        let n = f.payload.len().min(35);
        p[..n].copy_from_slice(&f.payload[..n]);
        let id = u16::from_le_bytes([p[28], p[29]]);
        let (ts, tc) = (p[30], p[31]);
        if let Some(suppressed) = self.log_allowed(f.peer, "unknown command") {
            tracing::info!(
                command = id,
                from = f.system_id,
                suppressed,
                "unknown command refused: {e}"
            );
        }
        if (ts == SYSTEM_ID || ts == 0) && (tc == COMPONENT_ID || tc == 0) {
            self.ack_raw(
                id,
                MavResult::MAV_RESULT_UNSUPPORTED,
                Origin {
                    peer: f.peer,
                    sys: f.system_id,
                    comp: f.component_id,
                },
            );
        }
    }

    pub(super) fn on_command_long(&mut self, c: &COMMAND_LONG_DATA, from: Origin) {
        self.on_command(Cmd {
            command: c.command,
            p: [
                c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
            ],
            int: None,
            from,
        })
    }

    pub(super) fn on_command_int(&mut self, c: &COMMAND_INT_DATA, from: Origin) {
        self.on_command(Cmd {
            command: c.command,
            p: [
                c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
            ],
            int: Some((c.frame as u32, c.x, c.y)),
            from,
        })
    }

    /// SET_MODE (QGroundControl's mode switch): PX4 custom modes only.
    pub(super) fn on_set_mode(&mut self, m: &SET_MODE_DATA) {
        if !m
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        {
            self.text(
                Severity::Warning,
                "SET_MODE refused: only custom (PX4) modes are supported",
            );
            return;
        }
        match modes::from_custom_mode(m.custom_mode) {
            Ok(mode) => self.request(Command::SetMode(mode), Then::TextOnDenial),
            Err(e) => self.text(Severity::Warning, &format!("SET_MODE refused: {e}")),
        }
    }

    pub(super) fn ack(&mut self, command: MavCmd, result: MavResult, target: Origin) {
        self.send_to(
            target.peer,
            &MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command,
                result,
                progress: 0,
                result_param2: 0,
                target_system: target.sys,
                target_component: target.comp,
            }),
        );
    }

    /// Sends a request to the loop; its reply is handled by `then`.
    pub(super) fn request(&mut self, command: Command, then: Then) {
        // A setpoint that came before this command goes before it (MAVSDK's offboard.start()
        // sends one and DO_SET_MODE in the same millisecond): per link, order is kept.
        self.flush_setpoint();
        let (req, rx) = Request::new(command);
        match self.requests.try_send(req) {
            Ok(()) => {
                let done = self.done_tx.clone();
                tokio::spawn(async move {
                    let r = tokio::time::timeout(ACK_TIMEOUT, rx)
                        .await
                        .ok()
                        .and_then(Result::ok);
                    let _ = done.send(Done(then, r)).await;
                });
            }
            Err(e) => {
                let why = match e {
                    mpsc::error::TrySendError::Full(_) => "busy",
                    mpsc::error::TrySendError::Closed(_) => "control loop stopped",
                };
                tracing::warn!(why, "request refused: the control loop has no room for it");
                self.on_done(Done(then, Some(Reply::TemporarilyRejected(why.into()))));
            }
        }
    }

    pub(super) fn on_done(&mut self, Done(then, reply): Done) {
        let reply = reply.unwrap_or_else(|| {
            Reply::TemporarilyRejected("the control loop did not answer in time".into())
        });
        match then {
            Then::CommandAck { command, target } => {
                let result = match &reply {
                    Reply::Accepted => MavResult::MAV_RESULT_ACCEPTED,
                    Reply::Denied(_) => MavResult::MAV_RESULT_DENIED,
                    Reply::TemporarilyRejected(_) => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                };
                self.ack(command, result, target);
                if let Reply::Denied(why) | Reply::TemporarilyRejected(why) = &reply {
                    self.text(Severity::Warning, why);
                }
            }
            Then::PlanAck {
                target,
                mission_type,
                items,
                fence,
            } => self.on_plan_reply(target, mission_type, items, fence, &reply),
            Then::MissionAck { target, items } => {
                if reply == Reply::Accepted {
                    self.mission = items;
                    self.mission_ack(
                        target,
                        MavMissionType::MAV_MISSION_TYPE_MISSION,
                        MavMissionResult::MAV_MISSION_ACCEPTED,
                    );
                    tracing::info!(items = self.mission.len(), "mission accepted");
                } else {
                    self.mission_ack(
                        target,
                        MavMissionType::MAV_MISSION_TYPE_MISSION,
                        MavMissionResult::MAV_MISSION_ERROR,
                    );
                }
            }
            Then::TextOnDenial => {
                if let Reply::Denied(why) | Reply::TemporarilyRejected(why) = &reply {
                    self.text(Severity::Warning, why);
                }
            }
        }
    }

    /// Sends a command that must not be lost (rebuilds, settings): when the loop has no room,
    /// it waits in `deferred` for the next tick.
    pub(super) fn forward(&mut self, c: Command) {
        let (req, _rx) = Request::new(c);
        if let Err(mpsc::error::TrySendError::Full(r)) = self.requests.try_send(req) {
            self.deferred.push_back(r.command);
        }
    }

    /// The tick's try again of the forwarded commands that found no room, in order.
    pub(super) fn send_deferred(&mut self) {
        while let Some(c) = self.deferred.pop_front() {
            let (req, _rx) = Request::new(c);
            if let Err(mpsc::error::TrySendError::Full(r)) = self.requests.try_send(req) {
                self.deferred.push_front(r.command);
                break;
            }
        }
    }

    /// The commands' dispatch: each command to its handler (here, or in the module of its
    /// microservice: `guided`, `streams`); an unknown one is UNSUPPORTED.
    pub(super) fn on_command(&mut self, c: Cmd) {
        use MavCmd as C;
        match c.command {
            C::MAV_CMD_COMPONENT_ARM_DISARM => self.on_arm_disarm(&c),
            C::MAV_CMD_NAV_TAKEOFF => self.on_takeoff(&c),
            C::MAV_CMD_NAV_LAND => self.request(Command::Land, Then::command_ack(&c)),
            C::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                self.request(Command::ReturnToLaunch, Then::command_ack(&c))
            }
            C::MAV_CMD_DO_SET_MODE => self.on_do_set_mode(&c),
            C::MAV_CMD_MISSION_START => self.on_mission_start(&c),
            C::MAV_CMD_DO_SET_MISSION_CURRENT => self.on_set_mission_current(&c),
            C::MAV_CMD_DO_CHANGE_SPEED => self.on_change_speed(&c),
            C::MAV_CMD_INJECT_FAILURE => self.on_inject(&c),
            C::MAV_CMD_SET_MESSAGE_INTERVAL => self.on_set_interval(&c),
            C::MAV_CMD_GET_MESSAGE_INTERVAL => self.on_get_interval(&c),
            C::MAV_CMD_REQUEST_MESSAGE => self.on_request_message(&c),
            C::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                self.accept_and_send(&c, telemetry::MSG_AUTOPILOT_VERSION)
            }
            C::MAV_CMD_REQUEST_PROTOCOL_VERSION => {
                self.accept_and_send(&c, telemetry::MSG_PROTOCOL_VERSION)
            }
            C::MAV_CMD_GET_HOME_POSITION => self.accept_and_send(&c, telemetry::MSG_HOME_POSITION),
            C::MAV_CMD_DO_REPOSITION => self.on_reposition(&c),
            C::MAV_CMD_DO_CHANGE_ALTITUDE => self.on_change_altitude(&c),
            C::MAV_CMD_DO_ORBIT => self.on_orbit(&c),
            C::MAV_CMD_DO_SET_HOME => self.on_set_home(&c),
            C::MAV_CMD_DO_PAUSE_CONTINUE => self.on_pause_continue(&c),
            C::MAV_CMD_DO_MOTOR_TEST => self.on_motor_test(&c),
            C::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN => self.on_reboot_shutdown(&c),
            other => {
                tracing::info!(command = ?other, "unsupported command");
                self.ack(other, MavResult::MAV_RESULT_UNSUPPORTED, c.from);
            }
        }
    }

    /// Answers a command with `result` and says why.
    pub(super) fn refuse_command(&mut self, c: &Cmd, result: MavResult, why: &str) {
        self.ack(c.command, result, c.from);
        self.text(Severity::Warning, why);
    }

    /// ACCEPTED, then the message asked for, to the asker.
    fn accept_and_send(&mut self, c: &Cmd, id: u32) {
        self.ack(c.command, MavResult::MAV_RESULT_ACCEPTED, c.from);
        self.send_once(id, c.from.peer);
    }

    /// COMPONENT_ARM_DISARM: exactly 1 arms and exactly 0 disarms (PX4 refuses any other
    /// action): a NaN or a stray value must never stop the motors in flight. param2 21196
    /// forces.
    fn on_arm_disarm(&mut self, c: &Cmd) {
        let force = c.p[1] == CMD_FORCE_MAGIC;
        let cmd = if c.p[0] == 1.0 {
            Command::Arm { force }
        } else if c.p[0] == 0.0 {
            Command::Disarm { force }
        } else {
            let why = format!(
                "arm/disarm refused: param1 {} is neither 1 (arm) nor 0 (disarm)",
                c.p[0]
            );
            return self.refuse_command(c, MavResult::MAV_RESULT_DENIED, &why);
        };
        self.request(cmd, Then::command_ack(c));
    }

    /// NAV_TAKEOFF: param7 the altitude, AMSL (a COMMAND_INT's frame: 1 NED down, other
    /// relative frames above home); NaN: MIS_TAKEOFF_ALT.
    fn on_takeoff(&mut self, c: &Cmd) {
        let p = c.p;
        let alt = match c.int {
            Some((frame, _, _)) if p[6].is_finite() => match frame {
                0 | 5 => Some(f64::from(p[6]) - self.cfg.origin.alt_m),
                1 => Some(-f64::from(p[6])),
                _ => Some(f64::from(p[6])),
            },
            None if p[6].is_finite() => Some(f64::from(p[6]) - self.cfg.origin.alt_m),
            _ => None,
        };
        if let Some(a) = alt {
            if !(0.2..=100.0).contains(&a) {
                let why = format!("takeoff refused: {:.1} m AMSL is {a:.1} m above home (param7 is AMSL; NaN = MIS_TAKEOFF_ALT)", p[6]);
                return self.refuse_command(c, MavResult::MAV_RESULT_DENIED, &why);
            }
        }
        self.request(Command::Takeoff { altitude_m: alt }, Then::command_ack(c));
    }

    /// DO_SET_MODE: param1 the base mode (custom only), param2 and param3 PX4's main and sub
    /// modes.
    fn on_do_set_mode(&mut self, c: &Cmd) {
        if (c.p[0] as u32) & 1 == 0 {
            return self.refuse_command(
                c,
                MavResult::MAV_RESULT_DENIED,
                "mode refused: only custom (PX4) modes are supported",
            );
        }
        match modes::from_px4(c.p[1] as u8, c.p[2] as u8) {
            Ok(mode) => self.request(Command::SetMode(mode), Then::command_ack(c)),
            Err(e) => self.refuse_command(
                c,
                MavResult::MAV_RESULT_DENIED,
                &format!("mode refused: {e}"),
            ),
        }
    }

    /// MISSION_START: param1 the first item (NaN or negative: where the mission is).
    fn on_mission_start(&mut self, c: &Cmd) {
        let first = if c.p[0].is_finite() && c.p[0] >= 0.0 {
            Some(c.p[0] as usize)
        } else {
            None
        };
        self.request(Command::StartMission { first }, Then::command_ack(c));
    }

    /// DO_SET_MISSION_CURRENT: param1 an item of the stored mission.
    fn on_set_mission_current(&mut self, c: &Cmd) {
        let p = c.p;
        if p[0].is_finite() && p[0] >= 0.0 && (p[0] as usize) < self.mission.len() {
            self.request(
                Command::SetCurrentMissionItem(p[0] as usize),
                Then::command_ack(c),
            );
        } else {
            let why = format!("mission item {} does not exist", p[0]);
            self.refuse_command(c, MavResult::MAV_RESULT_DENIED, &why);
        }
    }

    /// DO_CHANGE_SPEED: param2 the speed; a negative or NaN one ("no change") is accepted
    /// as is.
    fn on_change_speed(&mut self, c: &Cmd) {
        let v = c.p[1];
        if !v.is_finite() || v < 0.0 {
            self.ack(c.command, MavResult::MAV_RESULT_ACCEPTED, c.from);
        } else {
            self.request(Command::ChangeSpeed(f64::from(v)), Then::command_ack(c));
        }
    }

    pub(super) fn on_inject(&mut self, c: &Cmd) {
        let then = Then::CommandAck {
            command: c.command,
            target: c.from,
        };
        let (unit, kind, instance) = (c.p[0] as u32, c.p[1] as u32, c.p[2]);
        if !self.store.model().failure_injection {
            self.ack(c.command, MavResult::MAV_RESULT_DENIED, c.from);
            self.text(
                Severity::Warning,
                "failure injection disabled: set SYS_FAILURE_EN to 1",
            );
            return;
        }
        if unit != FAILURE_UNIT_MOTOR && unit != FAILURE_UNIT_ESC {
            self.ack(c.command, MavResult::MAV_RESULT_UNSUPPORTED, c.from);
            self.text(
                Severity::Warning,
                &format!("failure unit {unit} not supported (motors only: 101)"),
            );
            return;
        }
        // Instance 0 is every motor, as MAVLink defines it ("0 to signal all").
        if !(instance.is_finite() && (0.0..=8.0).contains(&instance) && instance.fract() == 0.0) {
            self.ack(c.command, MavResult::MAV_RESULT_DENIED, c.from);
            self.text(
                Severity::Warning,
                &format!("failure refused: instance {instance} is not a motor 1..8 (or 0 for all)"),
            );
            return;
        }
        let motors = match instance as usize {
            0 => Motors::All,
            m => Motors::One(m),
        };
        match kind {
            FAILURE_TYPE_OK => self.request(Command::RestoreMotor { motors }, then),
            FAILURE_TYPE_OFF => self.request(
                Command::InjectMotorFailure {
                    motors,
                    effectiveness: 0.0,
                },
                then,
            ),
            FAILURE_TYPE_SLOW => {
                let l = if c.p[3].is_finite() && c.p[3] > 0.0 {
                    f64::from(c.p[3])
                } else {
                    0.5
                };
                if l >= 1.0 {
                    self.ack(c.command, MavResult::MAV_RESULT_DENIED, c.from);
                    self.text(
                        Severity::Warning,
                        &format!("failure refused: remaining thrust {l} must be below 1"),
                    );
                    return;
                }
                self.request(
                    Command::InjectMotorFailure {
                        motors,
                        effectiveness: l,
                    },
                    then,
                );
            }
            _ => {
                self.ack(c.command, MavResult::MAV_RESULT_UNSUPPORTED, c.from);
                self.text(
                    Severity::Warning,
                    &format!(
                        "failure type {kind} not supported for motors (0 ok, 1 off, 5 partial)"
                    ),
                );
            }
        }
    }
}

impl Then {
    pub(super) fn command_ack(c: &Cmd) -> Self {
        Then::CommandAck {
            command: c.command,
            target: c.from,
        }
    }
}
