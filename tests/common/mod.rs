//! Helpers shared by the integration tests: the `octoftc` binary run as a user runs it, scratch
//! directories, and the flight specification of a lockstep flight in the paper's world. A test
//! file uses them with `mod common;` (each test file compiles its own copy, so what one file
//! does not use is no warning).

#![allow(dead_code)]

use octoftc::config::Config;
use octoftc::fdi::FdiMode;
use octoftc::flight::{parse_failures, FlightSpec};
use octoftc::ftc::StrategyKind;
use octoftc_mission::Scenario;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the `octoftc` binary with `args` and waits for it.
pub fn octoftc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_octoftc"))
        .args(args)
        .output()
        .expect("run octoftc")
}

/// Runs the `octoftc` binary with `args` in `cwd`: its exit code (-1 if a signal ended it) and
/// its stderr.
pub fn octoftc_in(args: &[&str], cwd: &Path) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_octoftc"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap();
    (o.status.code().unwrap_or(-1), stderr(&o))
}

/// What a run wrote to stderr, as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A fresh, empty scratch directory for the test `name` of the test file `suite`.
pub fn scratch(suite: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "octoftc-{suite}-test-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A flight in the paper's world (the plant is the controller's model) with the failures of
/// `failures` as `--failures` reads them ("paper", "none", "6@20,2@21:0.5", ...), no trace.
pub fn paper_flight(
    scenario: Scenario,
    strategy: StrategyKind,
    fdi: FdiMode,
    seed: u64,
    failures: &str,
) -> FlightSpec {
    FlightSpec {
        scenario,
        strategy,
        seed,
        fdi,
        world: octoftc_sim::World::Paper,
        failures: parse_failures(failures, &Config::paper()).unwrap(),
        trace_every: 0,
    }
}
