//! The parameters of one vehicle: values by name and index, validated changes, and the hash
//! QGroundControl checks its parameter cache with.

use super::table::{PARAMS, QGC_VOLATILE};
use super::validate::{check_model, check_value, ParamError};
use super::{Effect, Model, ParamDef, ParamType};

/// The parameters of one vehicle.
#[derive(Debug, Clone)]
pub struct ParamStore {
    model: Model,
    /// The model the store was made with: the values without the parameter file (built in and
    /// the configuration file's), what a GCS shows as defaults.
    defaults: Model,
}

/// Parses a parameter name from MAVLink's 16 NUL-padded bytes.
pub fn name_from_bytes(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).trim().to_string()
}

/// CRC-32 without the initial and final inversion (QGC's `QGC::crc32`, PX4's `crc32part`).
pub(crate) fn crc32_part(mut crc: u32, bytes: &[u8]) -> u32 {
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    crc
}

impl ParamStore {
    pub fn new(model: Model) -> Self {
        Self {
            defaults: model.clone(),
            model,
        }
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn len(&self) -> usize {
        PARAMS.len()
    }

    pub fn is_empty(&self) -> bool {
        PARAMS.is_empty()
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        PARAMS.iter().position(|p| p.name == name)
    }

    pub fn def(&self, index: usize) -> Option<&'static ParamDef> {
        PARAMS.get(index)
    }

    /// The value in force, as the parameter protocol carries it (f32).
    pub fn value(&self, index: usize) -> Option<f32> {
        PARAMS.get(index).map(|p| p.read(&self.model) as f32)
    }

    /// The default of a parameter (see [`ParamStore::new`]), as [`ParamStore::value`] gives it.
    pub fn default_value(&self, index: usize) -> Option<f32> {
        PARAMS.get(index).map(|p| p.read(&self.defaults) as f32)
    }

    /// Validates and applies a change. `kind`: the type the client claims (None: not said).
    /// Returns the index and effect; on error nothing changed.
    pub fn set(
        &mut self,
        name: &str,
        value: f64,
        kind: Option<ParamType>,
    ) -> Result<(usize, Effect), ParamError> {
        let index = self
            .index_of(name)
            .ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        let p = &PARAMS[index];
        let value = check_value(p, value, kind)?;
        let mut next = self.model.clone();
        p.write(&mut next, value);
        // The trajectory limits fly in both places; keep them equal.
        next.config.trajectory = next.settings.trajectory;
        check_model(&next, p.name)?;
        self.model = next;
        Ok((index, p.effect))
    }

    /// The hash QGroundControl checks its parameter cache with (`_HASH_CHECK`): CRC-32
    /// (reflected polynomial 0xEDB88320, no initial or final inversion, as QGC's and PX4's)
    /// over each parameter's name and the 4 bytes of its PARAM_VALUE, in name order, leaving out
    /// those QGC's PX4 metadata marks volatile.
    pub fn qgc_hash(&self) -> u32 {
        let mut order: Vec<usize> = (0..PARAMS.len())
            .filter(|&i| !QGC_VOLATILE.contains(&PARAMS[i].name))
            .collect();
        order.sort_by_key(|&i| PARAMS[i].name);
        let mut crc = 0u32;
        for i in order {
            let v = self.value(i).unwrap_or_default();
            let bits = match PARAMS[i].kind {
                ParamType::Real32 => v.to_bits(),
                ParamType::Int32 => (v as i32) as u32,
            };
            crc = crc32_part(crc, PARAMS[i].name.as_bytes());
            crc = crc32_part(crc, &bits.to_le_bytes());
        }
        crc
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ftc::StrategyKind;

    fn store() -> ParamStore {
        ParamStore::new(Model::default())
    }

    #[test]
    fn names_are_unique_short_and_defaults_are_in_range() {
        let s = store();
        for (i, p) in PARAMS.iter().enumerate() {
            assert!(p.name.len() <= 16, "{}", p.name);
            assert_eq!(s.index_of(p.name), Some(i), "{} is not unique", p.name);
            let v = f64::from(s.value(i).unwrap());
            assert!(v >= p.min - 1e-6 && v <= p.max + 1e-6, "{} = {v}", p.name);
        }
        for name in [
            "FTC_MODE",
            "FDI_DROP_RATIO",
            "FDI_CONFIRM_S",
            "CTL_RATE_HZ",
            "MIS_TAKEOFF_ALT",
            "SYS_FAILURE_EN",
            "RTL_RETURN_ALT",
        ] {
            assert!(s.index_of(name).is_some(), "{name}");
        }
    }

    #[test]
    fn nan_out_of_range_and_wrong_type_are_refused_and_nothing_changes() {
        let mut s = store();
        let i = s.index_of("MIS_TAKEOFF_ALT").unwrap();
        let before = s.value(i);
        assert!(matches!(
            s.set("MIS_TAKEOFF_ALT", f64::NAN, None),
            Err(ParamError::NotFinite { .. })
        ));
        assert!(matches!(
            s.set("MIS_TAKEOFF_ALT", 1e6, None),
            Err(ParamError::OutOfRange { .. })
        ));
        assert!(matches!(
            s.set("MIS_TAKEOFF_ALT", 2.0, Some(ParamType::Int32)),
            Err(ParamError::WrongType { .. })
        ));
        assert!(matches!(
            s.set("FTC_MODE", 1.5, None),
            Err(ParamError::NotInteger { .. })
        ));
        assert!(matches!(
            s.set("NO_SUCH", 1.0, None),
            Err(ParamError::Unknown(_))
        ));
        assert_eq!(s.value(i), before);
        assert_eq!(
            s.set("MIS_TAKEOFF_ALT", 3.5, Some(ParamType::Real32)),
            Ok((i, Effect::Settings))
        );
        assert_eq!(s.model().settings.takeoff_altitude_m, 3.5);
        // The default is the value the store was made with, whatever is set since.
        assert_eq!(s.default_value(i), before);
        assert_eq!(s.clone().default_value(i), before);
        assert_eq!(
            s.set("FTC_MODE", 2.0, Some(ParamType::Int32)).map(|r| r.1),
            Ok(Effect::Strategy)
        );
        assert_eq!(s.model().strategy, StrategyKind::Adaptive);
    }

    #[test]
    fn the_crc_behind_hash_check_is_crc32_without_inversions() {
        // The standard CRC-32 of "123456789" is 0xCBF43926 (with both inversions); without
        // them, as QGC and PX4 compute it: !crc32_part(!0, data) is the standard one.
        assert_eq!(!crc32_part(!0, b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32_part(0, b""), 0);
    }

    #[test]
    fn hash_check_changes_with_a_value_and_comes_back_with_it() {
        let mut s = store();
        let h = s.qgc_hash();
        assert_eq!(store().qgc_hash(), h, "the same values give the same hash");
        let before = s.value(s.index_of("MIS_TAKEOFF_ALT").unwrap()).unwrap();
        s.set("MIS_TAKEOFF_ALT", 3.5, None).unwrap();
        assert_ne!(s.qgc_hash(), h);
        s.set("MIS_TAKEOFF_ALT", f64::from(before), None).unwrap();
        assert_eq!(s.qgc_hash(), h);
    }

    #[test]
    fn qgc_setup_parameters_exist_with_honest_fixed_values() {
        let mut s = store();
        for (name, value) in [
            ("SYS_AUTOSTART", 12001.0),
            ("COM_RC_IN_MODE", 1.0),
            ("SYS_HAS_MAG", 0.0),
            ("CAL_MAG0_ID", 0.0),
            ("BAT1_SOURCE", -1.0),
        ] {
            let i = s.index_of(name).unwrap_or_else(|| panic!("{name} missing"));
            assert_eq!(s.value(i), Some(value as f32), "{name}");
            assert!(
                s.set(name, value, None).is_ok(),
                "its own value is accepted"
            );
            assert!(matches!(
                s.set(name, value + 1.0, None),
                Err(ParamError::Fixed { .. })
            ));
        }
        assert_ne!(s.value(s.index_of("CAL_GYRO0_ID").unwrap()), Some(0.0));
        assert!(
            !s.to_qgc(1, 1).contains("SYS_AUTOSTART"),
            "fixed ones are not saved"
        );
    }
}
