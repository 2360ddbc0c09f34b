//! Tests of the table as a whole: the list a ground station reads (names, types, order,
//! count), the defaults against the model, and the metadata's consistency.

use super::*;

const I: ParamType = ParamType::Int32;
const R: ParamType = ParamType::Real32;

/// Every parameter served, in the order PARAM_REQUEST_LIST and param.pck send them, with its
/// type: a ground station's cache, a saved file and the client tests rely on these.
const SERVED: &[(&str, ParamType)] = &[
    ("FTC_MODE", I),
    ("FDI_DROP_RATIO", R),
    ("FDI_CONFIRM_S", R),
    ("FDI_PART_THR", R),
    ("FDI_PART_CONF_S", R),
    ("FDI_MIN_CUR_A", R),
    ("FDI_RUN_RATIO", R),
    ("FDI_SENS_TAU_S", R),
    ("SMC_LAM_Z", R),
    ("SMC_LAM_R", R),
    ("SMC_LAM_P", R),
    ("SMC_LAM_Y", R),
    ("SMC_K_Z", R),
    ("SMC_K_R", R),
    ("SMC_K_P", R),
    ("SMC_K_Y", R),
    ("SMC_KSW_Z", R),
    ("SMC_KSW_R", R),
    ("SMC_KSW_P", R),
    ("SMC_KSW_Y", R),
    ("SMC_EPS", R),
    ("POS_LAM", R),
    ("POS_K", R),
    ("POS_KSW", R),
    ("POS_EPS", R),
    ("POS_TILT_MAX", R),
    ("ALLOC_ETA1", R),
    ("ALLOC_ETA2", R),
    ("ALLOC_RECOV_S", R),
    ("ALLOC_RECOV_DZ", R),
    ("MPX_MAX_GAIN", R),
    ("ADP_GAMMA_Z", R),
    ("ADP_GAMMA_R", R),
    ("ADP_GAMMA_P", R),
    ("ADP_GAMMA_Y", R),
    ("ADP_MIN_RATIO", R),
    ("ADP_MAX_RATIO", R),
    ("CTL_RATE_HZ", R),
    ("TRJ_MAX_ACC", R),
    ("TRJ_MAX_VEL", R),
    ("MIS_TAKEOFF_ALT", R),
    ("RTL_RETURN_ALT", R),
    ("RTL_DESCEND_ALT", R),
    ("RTL_MIN_DIST", R),
    ("RTL_CONE_ANG", I),
    ("COM_DISARM_LAND", R),
    ("COM_DISARM_PRFLT", R),
    ("COM_OF_LOSS_T", R),
    ("COM_OBL_RC_ACT", I),
    ("COM_DL_LOSS_T", I),
    ("NAV_DLL_ACT", I),
    ("COM_POS_FS_DELAY", I),
    ("FS_IMU_LOSS_T", R),
    ("FS_ESC_LOSS_T", R),
    ("FS_IMU_ACT", I),
    ("BAT_LOW_THR", R),
    ("BAT_CRIT_THR", R),
    ("BAT_EMERGEN_THR", R),
    ("COM_LOW_BAT_ACT", I),
    ("MPC_XY_VEL_MAX", R),
    ("MPC_Z_VEL_MAX_UP", R),
    ("MPC_Z_VEL_MAX_DN", R),
    ("MPC_ACC_HOR", R),
    ("MPC_XY_CRUISE", R),
    ("MPC_Z_V_AUTO_UP", R),
    ("MPC_Z_V_AUTO_DN", R),
    ("MPC_TKO_SPEED", R),
    ("MPC_LAND_SPEED", R),
    ("MPC_LAND_ALT1", R),
    ("MPC_LAND_ALT2", R),
    ("GF_MAX_HOR_DIST", R),
    ("GF_MAX_VER_DIST", R),
    ("GF_ACTION", I),
    ("SYS_FAILURE_EN", I),
    ("MAV_SIGN_CFG", I),
    ("MAV_SIGN_RO", I),
    ("TLOG_MAX_MB", R),
    ("MAV_GPS_RAW", I),
    ("SYS_AUTOSTART", I),
    ("MAV_SYS_ID", I),
    ("SYS_PARAM_VER", I),
    ("SYS_HAS_MAG", I),
    ("CAL_GYRO0_ID", I),
    ("CAL_ACC0_ID", I),
    ("CAL_MAG0_ID", I),
    ("CAL_MAG1_ID", I),
    ("CAL_MAG2_ID", I),
    ("CAL_MAG3_ID", I),
    ("CAL_MAG0_ROT", I),
    ("CAL_MAG1_ROT", I),
    ("CAL_MAG2_ROT", I),
    ("CAL_MAG3_ROT", I),
    ("SENS_BOARD_ROT", I),
    ("SENS_BOARD_X_OFF", R),
    ("SENS_BOARD_Y_OFF", R),
    ("SENS_BOARD_Z_OFF", R),
    ("SENS_DPRES_OFF", R),
    ("COM_RC_IN_MODE", I),
    ("COM_RC_LOSS_T", R),
    ("NAV_RCL_ACT", I),
    ("RC_MAP_ROLL", I),
    ("RC_MAP_PITCH", I),
    ("RC_MAP_YAW", I),
    ("RC_MAP_THROTTLE", I),
    ("RC_MAP_FLAPS", I),
    ("RC_MAP_AUX1", I),
    ("RC_MAP_AUX2", I),
    ("RC_MAP_FLTMODE", I),
    ("RC_MAP_MODE_SW", I),
    ("COM_FLTMODE1", I),
    ("COM_FLTMODE2", I),
    ("COM_FLTMODE3", I),
    ("COM_FLTMODE4", I),
    ("COM_FLTMODE5", I),
    ("COM_FLTMODE6", I),
    ("BAT1_SOURCE", I),
    ("BAT1_N_CELLS", I),
    ("BAT1_V_CHARGED", R),
    ("BAT1_V_EMPTY", R),
    ("BAT1_V_LOAD_DROP", R),
    ("SYS_HITL", I),
    ("CP_DIST", R),
    ("COM_OBS_AVOID", I),
    ("RTL_LAND_DELAY", R),
    ("TRIG_MODE", I),
    ("UAVCAN_ENABLE", I),
];

#[test]
fn the_served_list_is_pinned_names_types_order_and_count() {
    assert_eq!(PARAMS.len(), 126);
    assert_eq!(PARAMS.len(), SERVED.len());
    for (i, (p, (name, kind))) in PARAMS.iter().zip(SERVED).enumerate() {
        assert_eq!((p.name, p.kind), (*name, *kind), "parameter {i}");
    }
}

#[test]
fn every_default_is_what_a_default_model_reads() {
    let model = Model::default();
    for p in PARAMS {
        assert_eq!(p.read(&model), p.default, "{}", p.name);
    }
    let store = ParamStore::new(model);
    for (i, p) in PARAMS.iter().enumerate() {
        assert_eq!(store.value(i), Some(p.default as f32), "{}", p.name);
    }
}

#[test]
fn fixed_parameters_have_one_value_and_the_others_a_range() {
    for p in PARAMS {
        if p.is_fixed() {
            assert_eq!((p.min, p.max), (p.default, p.default), "{}", p.name);
            assert_eq!(p.effect, Effect::Bridge, "{}", p.name);
            assert!(!p.is_saved(), "{}", p.name);
        } else {
            assert!(p.min < p.max, "{}", p.name);
            assert!(p.min <= p.default && p.default <= p.max, "{}", p.name);
        }
    }
}

#[test]
fn the_metadata_is_complete_and_shown_without_losing_digits() {
    for p in PARAMS {
        assert!(!p.short.is_empty() && !p.short.ends_with('.'), "{}", p.name);
        assert!(
            !p.short.contains('\n') && !p.long.contains('\n'),
            "{}",
            p.name
        );
        assert!(p.long.is_empty() || p.long.ends_with('.'), "{}", p.name);
        assert!(!p.unit.contains(' '), "{}", p.name);
        assert!(!p.group.label().is_empty(), "{}", p.name);
        let scale = 10f64.powi(i32::from(p.decimals));
        for v in [p.default, p.min, p.max] {
            assert!(
                ((v * scale).round() - v * scale).abs() < 1e-6,
                "{}: {v} needs more than {} decimals",
                p.name,
                p.decimals
            );
        }
        if p.kind == ParamType::Int32 {
            assert_eq!(p.decimals, 0, "{}", p.name);
            assert!(p.unit != "norm", "{}", p.name);
        }
    }
}

#[test]
fn enum_values_are_exactly_the_values_a_set_accepts() {
    for (i, p) in PARAMS.iter().enumerate() {
        assert!(p.bits.iter().all(|(b, name)| *b < 32 && !name.is_empty()));
        if p.values.is_empty() {
            continue;
        }
        assert_eq!(p.kind, ParamType::Int32, "{}", p.name);
        assert!(
            p.values.windows(2).all(|w| w[0].0 < w[1].0),
            "{}: values in order, each once",
            p.name
        );
        assert!(p.values.iter().all(|(_, label)| !label.is_empty()));
        assert!(
            p.values.iter().any(|(v, _)| f64::from(*v) == p.default),
            "{}: the default is one of its values",
            p.name
        );
        // Every whole number of the range: accepted exactly when listed.
        let mut v = p.min;
        while v <= p.max {
            let mut s = ParamStore::new(Model::default());
            let listed = p.values.iter().any(|(x, _)| f64::from(*x) == v);
            let accepted = s.set(p.name, v, Some(p.kind)).is_ok();
            assert_eq!(accepted, listed, "{} = {v}", p.name);
            if accepted {
                assert_eq!(s.value(i), Some(v as f32), "{} = {v}", p.name);
            }
            v += 1.0;
        }
    }
}

#[test]
fn reboot_required_is_the_restart_effect() {
    let reboot: Vec<&str> = PARAMS
        .iter()
        .filter(|p| p.reboot_required())
        .map(|p| p.name)
        .collect();
    assert_eq!(reboot, ["CTL_RATE_HZ", "TLOG_MAX_MB"]);
}
