//! `report.md` of the robustness campaign: one table per fault class, rows sequence x scenario
//! x strategy; and, where flights ended on sets the health policy does not continue on, what
//! the stack did there.

use super::super::report::{ranges, table};
use super::spec::FaultSet;
use super::summary::{GroupStats, RobustSummary};
use std::fmt::Write;

fn num(v: f64, digits: usize) -> String {
    if v.is_nan() {
        "-".to_string()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.to_string()
    } else {
        format!("{v:.digits$}")
    }
}

/// Header of the per-class table.
pub const CLASS_TABLE_HEADER: [&str; 24] = [
    "sequence",
    "scenario",
    "strategy",
    "flights",
    "survived",
    "landed",
    "descended",
    "crashed",
    "lost",
    "FDI median s",
    "FDI p95 s",
    "FDI max s",
    "missed",
    "missed surv.",
    "false alarms",
    "max ex",
    "max ey",
    "max ez",
    "RMS ex",
    "RMS ey",
    "RMS ez",
    "max yaw deg",
    "sat mean s",
    "sat max s",
];

fn row(g: &GroupStats) -> Vec<String> {
    let o = &g.outcomes;
    vec![
        g.key.sequence.name().to_string(),
        g.key.scenario.name().to_string(),
        g.key.strategy.name().to_string(),
        g.flights.to_string(),
        format!("{}/{}", g.survived, g.flights),
        o.landed.to_string(),
        o.descended.to_string(),
        o.crashed.to_string(),
        o.lost.to_string(),
        num(g.latency_s.median, 3),
        num(g.latency_s.p95, 3),
        num(g.latency_s.max, 3),
        format!("{}/{}", g.missed, g.injected),
        g.missed_in_survived.to_string(),
        g.false_alarms.to_string(),
        num(g.max.ex, 3),
        num(g.max.ey, 3),
        num(g.max.ez, 3),
        num(g.rms.ex, 3),
        num(g.rms.ey, 3),
        num(g.rms.ez, 3),
        num(g.max_yaw_error_deg, 1),
        num(g.saturated_mean_s, 2),
        num(g.saturated_max_s, 2),
    ]
}

/// The table of one fault class.
pub fn class_table(s: &RobustSummary, faults: FaultSet) -> String {
    let rows: Vec<Vec<String>> = s
        .groups
        .iter()
        .filter(|g| g.key.faults == faults)
        .map(row)
        .collect();
    table(&CLASS_TABLE_HEADER, &rows)
}

/// What the stack did on the sets it cannot continue on, per class.
fn beyond_table(s: &RobustSummary) -> Option<String> {
    let mut rows: Vec<Vec<String>> = Vec::new();
    for g in s.groups.iter().filter(|g| g.beyond_flights > 0) {
        for (set, o) in [
            ("land", &g.beyond_land),
            ("uncontrollable", &g.beyond_uncontrollable),
        ] {
            let n = o.survived + o.landed + o.descended + o.crashed + o.lost;
            if n == 0 {
                continue;
            }
            rows.push(vec![
                g.key.faults.name().to_string(),
                g.key.sequence.name().to_string(),
                g.key.scenario.name().to_string(),
                g.key.strategy.name().to_string(),
                set.to_string(),
                n.to_string(),
                o.survived.to_string(),
                o.landed.to_string(),
                o.descended.to_string(),
                o.crashed.to_string(),
                o.lost.to_string(),
            ]);
        }
    }
    (!rows.is_empty()).then(|| {
        table(
            &[
                "faults",
                "sequence",
                "scenario",
                "strategy",
                "final set",
                "flights",
                "survived",
                "landed",
                "descended",
                "crashed",
                "lost",
            ],
            &rows,
        )
    })
}

/// `report.md`.
pub fn report(s: &RobustSummary) -> String {
    let c = &s.campaign;
    let mut out = String::new();
    let _ = writeln!(out, "# Robustness campaign\n");
    let names = |v: Vec<&str>| v.join(", ");
    let _ = writeln!(
        out,
        "World `{}`, FDI `{}`, fault classes {}, sequences {}, {} trial(s) per group (seeds {} + trial; trials {} covered), scenarios {}, strategies {}, flights of {} s.\n",
        c.world.name(),
        serde_json::to_value(c.fdi).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default(),
        names(c.faults.iter().map(|f| f.name()).collect()),
        names(c.sequences.iter().map(|f| f.name()).collect()),
        c.trials,
        c.seed,
        ranges(&c.trials_covered),
        names(c.scenarios.iter().map(|f| f.name()).collect()),
        names(c.strategies.iter().map(|f| f.name()).collect()),
        c.duration_s,
    );
    let _ = writeln!(
        out,
        "Failures at {:?} s. `paper`: motors {:?}. `random`: drawn per trial among the {} ordered sequences of four \
         whose every prefix set the health policy continues on. `beyond`: drawn among the {} sequences that end on a \
         set it does not (land or uncontrollable). `partial`: effectiveness uniform in [{}, {}]; `mixed`: class drawn \
         per failure among stop, brake, seize, prop_loss, partial.\n",
        c.failure_times_s,
        c.paper_motors,
        c.random_sequences,
        c.beyond_sequences,
        c.partial_effectiveness[0],
        c.partial_effectiveness[1],
    );
    let _ = writeln!(
        out,
        "Columns: outcomes from the flight report (`survived`: no crash, within 1 m of the reference and above 0.3 m \
         after the climb). FDI latency from each injection to the first thrust-loss decision (`failed` or `partial`) on \
         its motor, over the detected injections; `missed`: injections never so declared, of those injected (a flight \
         lost before an injection counts it too); `missed surv.`: those in the survived flights; `false alarms`: decisions on a motor with no failure injected before them. Errors (m) over the metrics window \
         {:?} s: largest max and mean RMS over the survived flights; `max yaw` likewise. `sat`: time with some motor \
         at a limit, mean and largest over all flights.\n",
        c.metrics_window_s
    );
    for &f in &c.faults {
        let _ = writeln!(out, "## Fault class `{}`\n", f.name());
        out += &class_table(s, f);
        out.push('\n');
    }
    if let Some(t) = beyond_table(s) {
        let _ = writeln!(
            out,
            "## Sets the health policy does not continue on\n\nFlights whose final failure set (the true failures) the \
             health policy lands on (`land`: hover holds with little margin, or two axes are tied) or calls \
             `uncontrollable` (hover impossible within the motor limits), and how they ended.\n"
        );
        out += &t;
        out.push('\n');
    }
    out
}
