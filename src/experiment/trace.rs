//! One CSV per flight: the trace (time, position, reference, velocity, attitude, motor commands
//! and speeds, currents, FDI state), one row every `trace_every` control steps.
//!
//! Values are written with fixed decimals (0.1 mm / 1e-6 rad / 0.01 rad/s / 1 mA resolution),
//! and every statistic or figure made from a trace is made from the file as written, so a
//! merge of shards, which reads the files back, gives the same numbers as a single run.

use super::stats::{BoxStats, WindowBoxes};
use crate::flight::TraceSample;
use octoftc_hal::MOTORS;
use std::path::Path;

/// Columns of a flight CSV.
pub const COLUMNS: usize = 1 + 3 * 4 + 4 * MOTORS;

/// Column groups: names and decimals written.
fn groups() -> Vec<(Vec<String>, usize)> {
    let motors = |f: &dyn Fn(usize) -> String| (1..=MOTORS).map(f).collect::<Vec<_>>();
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    vec![
        (names(&["t_s"]), 3),
        (names(&["x_m", "y_m", "z_m"]), 6),
        (names(&["x_ref_m", "y_ref_m", "z_ref_m"]), 6),
        (names(&["vx_m_s", "vy_m_s", "vz_m_s"]), 5),
        (names(&["roll_rad", "pitch_rad", "yaw_rad"]), 6),
        (motors(&|i| format!("cmd{i}_rad_s")), 2),
        (motors(&|i| format!("speed{i}_rad_s")), 2),
        (motors(&|i| format!("current{i}_a")), 3),
        (motors(&|i| format!("fdi{i}_effectiveness")), 3),
    ]
}

/// The header of a flight CSV.
pub fn header() -> Vec<String> {
    groups().into_iter().flat_map(|(n, _)| n).collect()
}

fn decimals() -> Vec<usize> {
    groups()
        .into_iter()
        .flat_map(|(n, d)| std::iter::repeat_n(d, n.len()))
        .collect()
}

/// A sample as the row of its CSV columns.
pub fn flatten(s: &TraceSample) -> [f64; COLUMNS] {
    let mut out = [0.0; COLUMNS];
    let parts: [&[f64]; 9] = [
        &[s.t],
        &s.position,
        &s.reference,
        &s.velocity,
        &s.attitude,
        &s.command_rad_s,
        &s.speed_rad_s,
        &s.current_a,
        &s.fdi_effectiveness,
    ];
    let mut i = 0;
    for p in parts {
        for v in p {
            out[i] = *v;
            i += 1;
        }
    }
    out
}

/// The inverse of [`flatten`].
pub fn unflatten(r: &[f64; COLUMNS]) -> TraceSample {
    let a3 = |o: usize| [r[o], r[o + 1], r[o + 2]];
    let a8 = |o: usize| -> [f64; MOTORS] { std::array::from_fn(|i| r[o + i]) };
    TraceSample {
        t: r[0],
        position: a3(1),
        reference: a3(4),
        velocity: a3(7),
        attitude: a3(10),
        command_rad_s: a8(13),
        speed_rad_s: a8(13 + MOTORS),
        current_a: a8(13 + 2 * MOTORS),
        fdi_effectiveness: a8(13 + 3 * MOTORS),
    }
}

/// Writes a flight's trace.
pub fn write_csv(path: &Path, rows: &[TraceSample]) -> Result<(), String> {
    let io = |e: &dyn std::fmt::Display| format!("cannot write {}: {e}", path.display());
    let mut w = csv::Writer::from_path(path).map_err(|e| io(&e))?;
    w.write_record(header()).map_err(|e| io(&e))?;
    let dec = decimals();
    let mut cells: Vec<String> = Vec::with_capacity(COLUMNS);
    for s in rows {
        cells.clear();
        for (v, d) in flatten(s).iter().zip(&dec) {
            cells.push(format!("{v:.d$}"));
        }
        w.write_record(&cells).map_err(|e| io(&e))?;
    }
    w.flush().map_err(|e| io(&e))
}

/// Reads a flight's trace back, checking its columns.
pub fn read_csv(path: &Path) -> Result<Vec<TraceSample>, String> {
    let bad = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let mut r = csv::Reader::from_path(path).map_err(|e| bad(&e))?;
    let expected = header();
    let got: Vec<String> = r
        .headers()
        .map_err(|e| bad(&e))?
        .iter()
        .map(str::to_string)
        .collect();
    if got != expected {
        return Err(bad(&format!(
            "not an octoftc flight trace: expected the columns {}, found {}",
            expected.join(","),
            got.join(",")
        )));
    }
    let mut rows = Vec::new();
    for (line, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| bad(&e))?;
        let mut v = [0.0; COLUMNS];
        for (i, cell) in rec.iter().enumerate().take(COLUMNS) {
            v[i] = cell.parse().map_err(|_| {
                bad(&format!(
                    "row {}: column {} is not a number: '{cell}'",
                    line + 2,
                    expected[i]
                ))
            })?;
        }
        rows.push(unflatten(&v));
    }
    Ok(rows)
}

/// z, e_x, e_y, e_z of the samples with `t0 <= t <= t1`.
pub fn window_boxes(rows: &[TraceSample], window: [f64; 2]) -> WindowBoxes {
    let inside: Vec<&TraceSample> = rows
        .iter()
        .filter(|s| s.t >= window[0] && s.t <= window[1])
        .collect();
    let col = |f: &dyn Fn(&TraceSample) -> f64| {
        BoxStats::of(&inside.iter().map(|s| f(s)).collect::<Vec<_>>())
    };
    WindowBoxes {
        z: col(&|s| s.position[2]),
        ex: col(&|s| s.position[0] - s.reference[0]),
        ey: col(&|s| s.position[1] - s.reference[1]),
        ez: col(&|s| s.position[2] - s.reference[2]),
    }
}

/// The mean over trials of several traces on the same time grid, summed in the order added.
#[derive(Debug, Clone, Default)]
pub struct MeanTrace {
    n: usize,
    t: Vec<f64>,
    sums: Vec<[f64; COLUMNS]>,
}

impl MeanTrace {
    pub fn add(&mut self, rows: &[TraceSample]) -> Result<(), String> {
        if self.n == 0 {
            self.t = rows.iter().map(|s| s.t).collect();
            self.sums = rows.iter().map(flatten).collect();
        } else {
            if rows.len() != self.t.len()
                || rows
                    .iter()
                    .zip(&self.t)
                    .any(|(s, t)| (s.t - t).abs() > 1e-9)
            {
                return Err(format!(
                    "traces on different time grids ({} rows against {}): were the shards run with the same --trace-every?",
                    rows.len(),
                    self.t.len()
                ));
            }
            for (sum, s) in self.sums.iter_mut().zip(rows) {
                for (a, b) in sum.iter_mut().zip(flatten(s)) {
                    *a += b;
                }
            }
        }
        self.n += 1;
        Ok(())
    }

    pub fn count(&self) -> usize {
        self.n
    }

    /// The mean trace (its time is the common grid's).
    pub fn mean(&self) -> Vec<TraceSample> {
        let n = self.n.max(1) as f64;
        self.sums
            .iter()
            .zip(&self.t)
            .map(|(sum, t)| {
                let mut m = sum.map(|v| v / n);
                m[0] = *t;
                unflatten(&m)
            })
            .collect()
    }
}
