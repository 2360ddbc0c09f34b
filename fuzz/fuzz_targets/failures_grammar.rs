//! The `--failures` grammar (`paper`, `none`, `M@T[:CLASS],...`): never a panic, and what it
//! accepts is a motor 1..8 at a time in [0, MAX_FAILURE_TIME_S], each motor once unless its
//! earlier entries are partial losses with later ones strictly after them, and it reads back
//! the same when written out.
#![no_main]

use libfuzzer_sys::fuzz_target;
use octoftc::config::Config;
use octoftc::flight::{parse_failures, InjectedFault, MAX_FAILURE_TIME_S};
use octoftc_sim::MotorFailure;
use std::sync::OnceLock;

fuzz_target!(|data: &[u8]| {
    static CONFIG: OnceLock<Config> = OnceLock::new();
    let config = CONFIG.get_or_init(Config::paper);
    let text = String::from_utf8_lossy(data);
    let Ok(list) = parse_failures(&text, config) else {
        return;
    };
    for f in &list {
        assert!((1..=8).contains(&f.motor), "motor {} accepted", f.motor);
        assert!(
            f.time_s.is_finite() && (0.0..=MAX_FAILURE_TIME_S).contains(&f.time_s),
            "time {} accepted",
            f.time_s
        );
        // A motor named again: only after a partial loss of it, strictly later.
        for g in &list {
            if g.motor == f.motor && g.time_s >= f.time_s && !std::ptr::eq(f, g) {
                assert!(
                    matches!(
                        f.failure,
                        InjectedFault::Motor(MotorFailure::Partial { .. })
                    ) && g.time_s > f.time_s,
                    "motor {} accepted twice: {f:?} then {g:?}",
                    f.motor
                );
            }
        }
    }
    if matches!(text.trim(), "paper" | "none" | "") {
        return;
    }
    let written: Vec<String> = list
        .iter()
        .map(|f| format!("{}@{:?}:{}", f.motor, f.time_s, f.failure))
        .collect();
    let again = parse_failures(&written.join(","), config)
        .unwrap_or_else(|e| panic!("{written:?} does not parse again: {e}"));
    assert_eq!(again, list);
});
