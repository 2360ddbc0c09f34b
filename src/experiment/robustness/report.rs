//! `report.md` of the robustness campaign: one table per fault class, rows sequence x scenario
//! x strategy; and, where flights ended on sets the health policy does not continue on, what
//! the stack did there.

use super::super::report::{ranges, table};
use super::spec::{FaultSet, SequenceKind};
use super::summary::{GroupStats, RobustInfo, RobustSummary, DECIDED_CLASSES};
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
pub const CLASS_TABLE_HEADER: [&str; 27] = [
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
    "missed idled",
    "missed surv.",
    "false alarms",
    "healthy declared /1000",
    "handed back",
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
        format!("{}/{}", g.missed, g.thrust_losses),
        g.missed_idled.to_string(),
        g.missed_in_survived.to_string(),
        g.false_alarms.to_string(),
        format!(
            "{} ({})",
            num(g.healthy_declared_per_1000, 1),
            g.healthy_declared
        ),
        g.healthy_handed_back.to_string(),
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

/// Header of the telemetry-fault table (`--faults sensor`).
pub const SENSOR_TABLE_HEADER: [&str; 10] = [
    "sequence",
    "scenario",
    "strategy",
    "flights",
    "telemetry faults",
    "read as sensor",
    "flights reconfigured",
    "healthy declared",
    "survived",
    "crashed",
];

/// How the FDI read the telemetry faults of a class: as sensor or telemetry faults, or as
/// thrust losses (a reconfiguration on a motor that lost nothing).
fn sensor_table(s: &RobustSummary, faults: FaultSet) -> Option<String> {
    let rows: Vec<Vec<String>> = s
        .groups
        .iter()
        .filter(|g| g.key.faults == faults && g.sensor_faults > 0)
        .map(|g| {
            vec![
                g.key.sequence.name().to_string(),
                g.key.scenario.name().to_string(),
                g.key.strategy.name().to_string(),
                g.flights.to_string(),
                g.sensor_faults.to_string(),
                format!("{}/{}", g.sensor_read, g.sensor_faults),
                format!("{}/{}", g.flights_reconfigured, g.flights),
                g.healthy_declared.to_string(),
                format!("{}/{}", g.survived, g.flights),
                g.outcomes.crashed.to_string(),
            ]
        })
        .collect();
    (!rows.is_empty()).then(|| table(&SENSOR_TABLE_HEADER, &rows))
}

/// How well partial losses are estimated: the declared effectiveness 1 s after each.
fn estimate_table(s: &RobustSummary, faults: FaultSet) -> Option<String> {
    let rows: Vec<Vec<String>> = s
        .groups
        .iter()
        .filter(|g| g.key.faults == faults && g.estimate_error_1s.n > 0)
        .map(|g| {
            let e = &g.estimate_error_1s;
            vec![
                g.key.sequence.name().to_string(),
                g.key.scenario.name().to_string(),
                g.key.strategy.name().to_string(),
                e.n.to_string(),
                format!("{}/{}", g.estimate_within_0_1, e.n),
                num(e.median, 3),
                num(e.p95, 3),
                num(e.max, 3),
            ]
        })
        .collect();
    (!rows.is_empty()).then(|| {
        table(
            &[
                "sequence",
                "scenario",
                "strategy",
                "partial losses",
                "within 0.1 at 1 s",
                "error median",
                "error p95",
                "error max",
            ],
            &rows,
        )
    })
}

/// Survival of the `simultaneous` flights per size of the set failed together.
fn set_size_table(s: &RobustSummary) -> Option<String> {
    let rows: Vec<Vec<String>> = s
        .groups
        .iter()
        .flat_map(|g| {
            g.by_set_size.iter().map(move |z| {
                let o = &z.outcomes;
                vec![
                    g.key.faults.name().to_string(),
                    g.key.scenario.name().to_string(),
                    g.key.strategy.name().to_string(),
                    z.size.to_string(),
                    z.flights.to_string(),
                    format!("{}/{}", z.survived, z.flights),
                    o.landed.to_string(),
                    o.descended.to_string(),
                    o.crashed.to_string(),
                    o.lost.to_string(),
                ]
            })
        })
        .collect();
    (!rows.is_empty()).then(|| {
        table(
            &[
                "faults",
                "scenario",
                "strategy",
                "set size",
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

/// The largest heading error per fault class (rows) and sequence kind (columns), over the
/// survived flights of every scenario and strategy.
fn heading_table(s: &RobustSummary) -> Option<String> {
    let mut sequences: Vec<SequenceKind> = Vec::new();
    let mut classes: Vec<FaultSet> = Vec::new();
    for c in &s.by_class_sequence {
        if !sequences.contains(&c.sequence) {
            sequences.push(c.sequence);
        }
        if !classes.contains(&c.faults) {
            classes.push(c.faults);
        }
    }
    sequences.sort_by_key(|q| SequenceKind::ORDER.iter().position(|x| x == q));
    if classes.is_empty() {
        return None;
    }
    let rows: Vec<Vec<String>> = classes
        .iter()
        .map(|&f| {
            let mut row = vec![f.name().to_string()];
            for &q in &sequences {
                let cell = s
                    .by_class_sequence
                    .iter()
                    .find(|c| c.faults == f && c.sequence == q)
                    .map_or("".to_string(), |c| {
                        format!(
                            "{} ({}/{})",
                            num(c.max_yaw_error_deg, 1),
                            c.survived,
                            c.flights
                        )
                    });
                row.push(cell);
            }
            row
        })
        .collect();
    let mut header = vec!["faults"];
    header.extend(sequences.iter().map(|q| q.name()));
    Some(table(&header, &rows))
}

/// The confusion matrix of the whole campaign: true classes injected (rows) against the class
/// the FDI first gave them (columns).
fn confusion_table(s: &RobustSummary) -> Option<String> {
    let rows: Vec<Vec<String>> = s
        .confusion
        .iter()
        .filter(|r| r.injections > 0)
        .map(|r| {
            let mut row = vec![r.class.clone(), r.injections.to_string()];
            row.extend(r.decided.to_array().iter().map(|n| n.to_string()));
            row
        })
        .collect();
    let mut header = vec!["true class", "injections"];
    header.extend(DECIDED_CLASSES);
    (!rows.is_empty()).then(|| table(&header, &rows))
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
    write_campaign(&mut out, c);
    write_columns(&mut out, c);
    for &f in &c.faults {
        write_class(&mut out, s, f);
    }
    if let Some(t) = set_size_table(s) {
        let _ = writeln!(
            out,
            "## Simultaneous failures by set size\n\nThe `simultaneous` flights by the number of motors failed \
             together.\n"
        );
        out += &t;
        out.push('\n');
    }
    if let Some(t) = heading_table(s) {
        let _ = writeln!(
            out,
            "## Largest heading error per fault class and sequence\n\nDegrees, over the survived flights of every \
             scenario and strategy (survived / flights in brackets).\n"
        );
        out += &t;
        out.push('\n');
    }
    if let Some(t) = confusion_table(s) {
        let _ = writeln!(
            out,
            "## What the FDI first decided\n\nEvery injection by its true class (rows) and the class of the FDI's first \
             decision on its motor at or after it, of any kind (columns; `none`: never decided).\n"
        );
        out += &t;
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

/// What the campaign flew: world, FDI, classes, sequences, trials, and how failures are drawn.
fn write_campaign(out: &mut String, c: &RobustInfo) {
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
    let gaps = c.overlap_gap_s;
    let sets = &c.simultaneous_sets;
    let _ = writeln!(
        out,
        "Failure times {:?} s. `paper`: motors {:?} at those times. `random`: drawn per trial among the {} ordered \
         sequences of four whose every prefix set the health policy continues on. `beyond`: drawn among the {} \
         sequences that end on a set it does not (land or uncontrollable). `simultaneous`: one set drawn per trial, \
         its size uniform among 2, 3, 4, then uniform among the sets of that size the policy continues on ({} of 2, \
         {} of 3, {} of 4), all failing at the first time. `overlap`: four failures drawn as `random` (a draw of its \
         own), the first at the first time, each next {}-{} s after the previous. `partial`: effectiveness uniform in \
         [{}, {}]; `mixed`: class drawn per failure among stop, brake, seize, prop_loss, partial; `sensor`: a \
         telemetry fault drawn per failure among current_zero, current_stuck, rpm_stuck, telemetry_lost (no thrust \
         lost).\n",
        c.failure_times_s,
        c.paper_motors,
        c.random_sequences,
        c.beyond_sequences,
        sets.first().copied().unwrap_or(0),
        sets.get(1).copied().unwrap_or(0),
        sets.get(2).copied().unwrap_or(0),
        gaps[0],
        gaps[1],
        c.partial_effectiveness[0],
        c.partial_effectiveness[1],
    );
}

/// What the columns of the per-class tables mean.
fn write_columns(out: &mut String, c: &RobustInfo) {
    let _ = writeln!(
        out,
        "Columns: outcomes from the flight report (`survived`: no crash, within 1 m of the reference and above 0.3 m \
         after the climb). FDI latency from each injected thrust loss to the first thrust-loss decision (`failed` or \
         `partial`) on its motor, over the detected ones; `missed`: thrust losses never so declared, of those injected \
         (a flight lost before an injection counts it too); `missed idled`: those of them on a motor the allocator had \
         idled (commanded below the FDI's smallest judged force, `fdi.min_judged_force_n`, when the failure came: no \
         thrust to lose); `missed surv.`: the misses in the survived flights; `false alarms`: decisions of any kind on \
         a motor with no failure injected before them; `healthy declared /1000`: the thrust-loss ones among them, per \
         1,000 failures injected (their count in brackets); `handed back`: of those, the motors the FDI declared \
         healthy again later or that are not failed at the end. Errors (m) over the metrics window {:?} s: largest max \
         and mean RMS over the survived flights; `max yaw` likewise. `sat`: time with some motor at a limit, mean and \
         largest over all flights.\n",
        c.metrics_window_s
    );
}

/// The section of one fault class: its table, and its telemetry-fault and estimate tables
/// where it has those.
fn write_class(out: &mut String, s: &RobustSummary, f: FaultSet) {
    let _ = writeln!(out, "## Fault class `{}`\n", f.name());
    *out += &class_table(s, f);
    out.push('\n');
    if let Some(t) = sensor_table(s, f) {
        let _ = writeln!(
            out,
            "Telemetry faults: `read as sensor`: those some decision on their motor called a sensor or telemetry \
             fault; `flights reconfigured`: flights with some thrust-loss decision (`failed` or `partial`), the \
             allocation changed for a motor that lost nothing (or another); `healthy declared`: thrust-loss \
             decisions on motors with nothing injected.\n"
        );
        *out += &t;
        out.push('\n');
    }
    if let Some(t) = estimate_table(s, f) {
        let _ = writeln!(
            out,
            "Partial losses: the FDI's declared effectiveness of the motor 1 s after the failure against the \
             truth (`|declared - true|`; a motor not declared at all then counts as 1, healthy).\n"
        );
        *out += &t;
        out.push('\n');
    }
}
