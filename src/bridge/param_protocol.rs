//! The parameter protocol: PARAM_VALUE answers, PARAM_SET checked, saved, applied and echoed.

use super::*;
use crate::params::ParamDef;

/// The name QGroundControl's parameter cache is checked with (PX4's `_HASH_CHECK`).
pub(super) const HASH_CHECK: &str = "_HASH_CHECK";

/// The value a PARAM_SET of `def` claiming type `claimed` carries in `wire`, and the type the
/// store is to check it as.
fn set_value(def: &ParamDef, claimed: ParamType, wire: f32) -> (f64, ParamType) {
    match (def.kind, claimed) {
        (ParamType::Int32, ParamType::Int32) => {
            let bytewise = f64::from(i32::from_le_bytes(wire.to_le_bytes()));
            let cast = f64::from(wire);
            // Byte-wise (PX4, MAVSDK, QGC) first; a C-cast client (plain pymavlink) sends a
            // float whose bits are no small integer.
            let v = if (def.min..=def.max).contains(&bytewise)
                || !cast.is_finite()
                || cast.fract() != 0.0
            {
                bytewise
            } else {
                cast
            };
            (v, ParamType::Int32)
        }
        // ArduPilot's encoding: the value as a plain float, typed REAL32 (MAVProxy after its
        // param.pck download types every parameter so; many pymavlink scripts too). Taken as the
        // INT32 it stands for: the store still refuses a fraction, NaN, out of range. PX4
        // refuses the type mismatch.
        (ParamType::Int32, ParamType::Real32) => (f64::from(wire), ParamType::Int32),
        // A REAL32 parameter claimed INT32 keeps its claim: the store refuses it as WrongType.
        (ParamType::Real32, k) => (f64::from(wire), k),
    }
}

impl Bridge {
    /// PARAM_REQUEST_LIST: `_HASH_CHECK` first (QGroundControl then loads its cache and tells us
    /// to stop if the hash matches; others ignore it), then every parameter, to the asker.
    pub(super) fn on_param_list(&mut self, from: Origin) {
        // One request a message long answered by a hundred: at most one list a second per
        // peer, or a flood of requests would be amplified a hundredfold.
        let now = Instant::now();
        let Some(p) = self.peers.get_mut(&from.peer) else {
            return;
        };
        if p.listed
            .is_some_and(|t| now.duration_since(t) < PARAM_LIST_INTERVAL)
        {
            self.ignored += 1;
            return;
        }
        p.listed = Some(now);
        self.send_hash(from.peer);
        for i in 0..self.store.len() {
            self.send_param(i, Some(from.peer));
        }
    }

    /// PARAM_REQUEST_READ by index, or by name (`_HASH_CHECK` included).
    pub(super) fn on_param_read(&mut self, r: &PARAM_REQUEST_READ_DATA, from: Origin) {
        let name = name_from_bytes(&r.param_id[..]);
        if r.param_index < 0 && name == HASH_CHECK {
            self.send_hash(from.peer);
            return;
        }
        let index = if r.param_index >= 0 {
            Some(r.param_index as usize).filter(|i| *i < self.store.len())
        } else {
            self.store.index_of(&name)
        };
        match index {
            Some(i) => self.send_param(i, Some(from.peer)),
            None => {
                if let Some(suppressed) = self.log_allowed(from.peer, "unknown parameter") {
                    tracing::info!(%name, index = r.param_index, suppressed, "unknown parameter requested")
                }
            }
        }
    }

    fn send_hash(&mut self, peer: u32) {
        let mut id = [0u8; 16];
        id[..HASH_CHECK.len()].copy_from_slice(HASH_CHECK.as_bytes());
        let m = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: f32::from_bits(self.store.qgc_hash()),
            param_count: self.store.len() as u16,
            param_index: u16::MAX,
            param_id: id.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_UINT32,
        });
        self.send_to(peer, &m);
    }

    /// PARAM_VALUE of parameter `i`: to one peer (an answer) or to all (a change).
    pub(super) fn send_param(&mut self, i: usize, to: Option<u32>) {
        let (Some(def), Some(v)) = (self.store.def(i), self.store.value(i)) else {
            return;
        };
        let value = match def.kind {
            ParamType::Real32 => v,
            ParamType::Int32 => f32::from_bits((v as i32) as u32),
        };
        let param_type = match def.kind {
            ParamType::Real32 => MavParamType::MAV_PARAM_TYPE_REAL32,
            ParamType::Int32 => MavParamType::MAV_PARAM_TYPE_INT32,
        };
        let mut id = [0u8; 16];
        id[..def.name.len()].copy_from_slice(def.name.as_bytes());
        let m = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value,
            param_count: self.store.len() as u16,
            param_index: i as u16,
            param_id: id.into(),
            param_type,
        });
        match to {
            Some(peer) => self.send_to(peer, &m),
            None => self.send(&m),
        }
    }

    pub(super) fn on_param_set(&mut self, s: &PARAM_SET_DATA, from: Origin) {
        let name = name_from_bytes(&s.param_id[..]);
        if name == HASH_CHECK {
            // QGroundControl's "my cache matches, stop sending": the list went out at once, so
            // there is nothing to stop; no echo (PX4 sends none).
            return;
        }
        let Some(index) = self.store.index_of(&name) else {
            self.text_to(
                from.peer,
                Severity::Warning,
                &format!("unknown parameter {name}"),
            );
            return;
        };
        let def = self.store.def(index).expect("index from the table");
        let claimed = match s.param_type {
            MavParamType::MAV_PARAM_TYPE_REAL32 => Some(ParamType::Real32),
            MavParamType::MAV_PARAM_TYPE_INT32 => Some(ParamType::Int32),
            _ => None,
        };
        let Some(claimed) = claimed else {
            self.send_param(index, Some(from.peer));
            self.text_to(
                from.peer,
                Severity::Warning,
                &format!(
                    "{name}: type {:?} refused (it is {:?})",
                    s.param_type, def.kind
                ),
            );
            return;
        };
        let (value, kind) = set_value(def, claimed, s.param_value);
        let refuse = |b: &mut Self, why: String| {
            if let Some(suppressed) = b.log_allowed(from.peer, "parameter refused") {
                tracing::info!(%name, value, why, suppressed, "parameter change refused");
            }
            b.send_param(index, Some(from.peer));
            b.text_to(
                from.peer,
                Severity::Warning,
                &format!("param refused: {why}"),
            );
        };
        if def.name == "SYS_FAILURE_EN" && value != 0.0 && !self.cfg.simulation {
            return refuse(self, "failure injection exists in simulation only".into());
        }
        if def.effect == Effect::Controller && self.telemetry.borrow().armed {
            return refuse(
                self,
                format!("{name} cannot be changed while armed (not tunable in flight)"),
            );
        }
        let (i, effect) = match self.staged_store().set(&name, value, Some(kind)) {
            Ok(r) => r,
            Err(e) => {
                self.unstage_empty();
                return refuse(self, e.to_string());
            }
        };
        // The echo is the acknowledgement: it goes out only once the value is on disk, with
        // the group of sets it is saved with (`param_commit`).
        self.stage_set(i, name, value, from, effect);
    }

    /// The tick's change notifications that are due (see `Bridge::announce`).
    pub(super) fn announce_due_params(&mut self) {
        if self.announce.is_empty() {
            return;
        }
        let now = Instant::now();
        let due: Vec<usize> = self
            .announce
            .iter()
            .filter(|(at, _)| *at <= now)
            .map(|(_, i)| *i)
            .collect();
        self.announce.retain(|(at, _)| *at > now);
        for i in due {
            self.send_param(i, None);
        }
    }

    /// What a change does once it is in force: the bridge's own parameters are read where they
    /// are used; what the controller is built from is the vehicle's to rebuild (off its loop).
    pub(super) fn apply(&mut self, effect: Effect, name: &str) {
        match effect {
            Effect::Bridge => {}
            Effect::Restart => self.text(
                Severity::Notice,
                &format!("{name} takes effect after a restart"),
            ),
            Effect::Settings => self.forward(Command::SetSettings(Box::new(
                self.store.model().settings.clone(),
            ))),
            Effect::Strategy => self.forward(self.rebuild(Rebuild::Strategy)),
            Effect::Controller => {
                if self.telemetry.borrow().armed {
                    self.text(
                        Severity::Notice,
                        &format!("{name} takes effect when disarmed"),
                    );
                }
                self.forward(self.rebuild(Rebuild::Controller));
            }
        }
    }

    /// Asks the vehicle for a controller (or strategy) built from the parameters in force.
    pub(super) fn rebuild(&self, then: Rebuild) -> Command {
        let model = self.store.model();
        Command::Rebuild {
            config: Box::new(model.config.clone()),
            strategy: model.strategy,
            then,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::params::Model;

    fn store() -> ParamStore {
        ParamStore::new(Model::of(&Config::paper(), crate::ftc::StrategyKind::Stsmc))
    }

    /// What a PARAM_SET does to the store, as the handler checks it.
    fn set(s: &mut ParamStore, name: &str, claimed: ParamType, wire: f32) -> bool {
        let def = s.def(s.index_of(name).unwrap()).unwrap();
        let (value, kind) = set_value(def, claimed, wire);
        s.set(name, value, Some(kind)).is_ok()
    }

    #[test]
    fn an_int32_parameter_takes_bytewise_c_cast_and_ardupilot_real32_values() {
        let mut s = store();
        let i = s.index_of("COM_DL_LOSS_T").unwrap();
        assert!(set(
            &mut s,
            "COM_DL_LOSS_T",
            ParamType::Int32,
            f32::from_bits(12)
        ));
        assert_eq!(s.value(i), Some(12.0));
        assert!(set(&mut s, "COM_DL_LOSS_T", ParamType::Int32, 13.0));
        assert_eq!(s.value(i), Some(13.0));
        // MAVProxy after a param.pck download: REAL32 and the plain float.
        assert!(set(&mut s, "COM_DL_LOSS_T", ParamType::Real32, 14.0));
        assert_eq!(s.value(i), Some(14.0));
        // Still refused: a fraction, NaN, infinity, out of range, a value validation refuses,
        // a fixed parameter's other value; nothing changes.
        for wire in [14.5, f32::NAN, f32::INFINITY, 0.0, 301.0, 1e9, -1.0] {
            assert!(
                !set(&mut s, "COM_DL_LOSS_T", ParamType::Real32, wire),
                "{wire}"
            );
        }
        assert!(
            !set(&mut s, "NAV_DLL_ACT", ParamType::Real32, 5.0),
            "terminate is refused"
        );
        assert!(!set(&mut s, "SYS_AUTOSTART", ParamType::Real32, 4001.0));
        assert!(set(&mut s, "SYS_AUTOSTART", ParamType::Real32, 12001.0));
        assert_eq!(s.value(i), Some(14.0));
        // A REAL32 parameter claimed INT32 is still refused as the wrong type.
        let (v, k) = set_value(
            s.def(s.index_of("MIS_TAKEOFF_ALT").unwrap()).unwrap(),
            ParamType::Int32,
            f32::from_bits(2),
        );
        assert_eq!(k, ParamType::Int32);
        assert!(matches!(
            s.set("MIS_TAKEOFF_ALT", v, Some(k)),
            Err(crate::params::ParamError::WrongType { .. })
        ));
    }
}
