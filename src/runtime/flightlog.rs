//! The flight-data CSV: one row per [`LogSample`] (50 Hz of vehicle time), estimate, reference,
//! truth (simulation), attitude, motor commands, currents and the FDI's view. Written off the
//! loop by a blocking task fed through the bounded log channel.

use super::LogSample;
use std::io::Write;
use std::path::Path;
use tokio::sync::mpsc;

const HEADER: &str = "t_s,armed,mode,landed,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,ref_x_m,ref_y_m,ref_z_m,true_x_m,true_y_m,true_z_m,roll_rad,pitch_rad,yaw_rad,mission_seq,mission_state,strategy,battery_v,battery_a";

/// Writes every sample of `rx` to `path` until the channel closes.
pub fn spawn_writer(
    path: &Path,
    mut rx: mpsc::Receiver<LogSample>,
) -> std::io::Result<tokio::task::JoinHandle<()>> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let file = std::fs::File::create(path)?;
    Ok(tokio::task::spawn_blocking(move || {
        let mut w = std::io::BufWriter::new(file);
        let mut line = String::with_capacity(512);
        let mut header = HEADER.to_string();
        for m in 1..=8 {
            header.push_str(&format!(
                ",cmd{m}_rad_s,speed{m}_rad_s,current{m}_a,fdi_eff{m}"
            ));
        }
        if writeln!(w, "{header}").is_err() {
            return;
        }
        while let Some(s) = rx.blocking_recv() {
            use std::fmt::Write as _;
            let t = &s.telemetry;
            let truth = s.truth.map_or([f64::NAN; 3], |x| x.position_m);
            line.clear();
            let _ = write!(
                line,
                "{:.3},{},{:?},{:?},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.5},{:.5},{:.5},{},{:?},{},{:.3},{:.3}",
                t.time_s,
                u8::from(t.armed),
                t.mode,
                t.landed,
                t.position_m[0],
                t.position_m[1],
                t.position_m[2],
                t.velocity_m_s[0],
                t.velocity_m_s[1],
                t.velocity_m_s[2],
                t.reference_m[0],
                t.reference_m[1],
                t.reference_m[2],
                truth[0],
                truth[1],
                truth[2],
                t.attitude_rad[0],
                t.attitude_rad[1],
                t.attitude_rad[2],
                t.mission_seq,
                t.mission_state,
                t.strategy,
                t.battery_v,
                t.battery_a
            );
            for i in 0..8 {
                let _ = write!(
                    line,
                    ",{:.2},{:.2},{:.3},{:.3}",
                    t.motor_command_rad_s[i],
                    t.esc[i].speed_rad_s,
                    t.esc[i].current_a,
                    t.fdi_effectiveness[i]
                );
            }
            if writeln!(w, "{line}").is_err() {
                tracing::error!("flight CSV write failed; logging stops");
                return;
            }
        }
        let _ = w.flush();
    }))
}
