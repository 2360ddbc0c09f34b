//! The stack's configuration: one TOML file whose tables are those of the paper's
//! `reference/paper-setup.toml` (so that file loads as is) plus the choices the paper leaves
//! open. Every table and field is optional; what is missing keeps the paper's value or our
//! documented default. Unknown fields and bad values are refused with the field's name.
//!
//! Worlds: [`Config::for_world`] is the paper's setup in a simulated world (`paper`: the
//! plant is the controller's model; `realistic`: the robustness campaign's uncertainty,
//! sensors and gusts), and a file is applied on top of it ([`Config::load_in_world`]): a file
//! that sets `[sim.imu] rate_hz` changes only that field of the world.

use crate::allocation::AntiSaturation;
use crate::control::estimator::EstimatorNoise;
use crate::control::SmcGains;
use crate::fdi::FdiConfig;
use crate::ftc::{AdaptiveConfig, FtcConfig, MultiplexingConfig, StsmcConfig};
use octoftc_hal::Airframe;
use octoftc_mission::TrajectoryLimits;
#[cfg(feature = "sim")]
use octoftc_sim::{SimConfig, World};

/// The `[sim]` table: the simulator's configuration. A flight-only build (no feature `sim`)
/// keeps the table as read, unused, so one file serves both builds.
#[cfg(feature = "sim")]
pub type SimSection = SimConfig;
#[cfg(not(feature = "sim"))]
pub type SimSection = toml::Table;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The paper's figures, shipped with the project.
pub const PAPER_SETUP_TOML: &str = include_str!("../reference/paper-setup.toml");

/// Sliding-mode gains of eq. (58); index 0..3 = altitude z, roll, pitch, yaw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gains {
    pub lambda: [f64; 4],
    pub k: [f64; 4],
    #[serde(rename = "K")]
    pub switching: [f64; 4],
    pub epsilon: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            lambda: [3.0, 5.0, 5.0, 4.0],
            k: [3.0, 4.0, 4.0, 5.0],
            switching: [6.0, 5.0, 5.0, 6.0],
            epsilon: 0.15,
        }
    }
}

impl Gains {
    pub fn smc(&self) -> [SmcGains; 4] {
        std::array::from_fn(|i| SmcGains {
            lambda: self.lambda[i],
            k: self.k[i],
            switching: self.switching[i],
            epsilon: self.epsilon,
        })
    }
}

/// The x/y position loop (not given by the paper): the same integral sliding surface as the
/// paper's on x and y, giving a desired acceleration. Inside the boundary layer it acts as a
/// PID with derivative `lambda + K/eps` = 2.2 1/s and proportional `k + K lambda/eps` = 1.8 1/s^2
/// (a 1.3 rad/s, 0.8-damped loop: well below the attitude loop's bandwidth).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PositionGains {
    pub lambda: f64,
    pub k: f64,
    #[serde(rename = "K")]
    pub switching: f64,
    pub epsilon: f64,
    /// Largest roll/pitch reference, degrees.
    pub max_tilt_deg: f64,
}

impl Default for PositionGains {
    fn default() -> Self {
        Self {
            lambda: 1.2,
            k: 0.6,
            switching: 0.4,
            epsilon: 0.4,
            max_tilt_deg: 20.0,
        }
    }
}

impl PositionGains {
    pub fn smc(&self) -> SmcGains {
        SmcGains {
            lambda: self.lambda,
            k: self.k,
            switching: self.switching,
            epsilon: self.epsilon,
        }
    }
}

/// Control loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Control loop rate, Hz. 250 Hz: the IMU's 500 Hz halved, and the usual ESC update rate.
    pub rate_hz: f64,
    /// Estimator: motion-capture position noise std, m.
    pub estimator_position_noise_m: f64,
    /// Estimator: unmodelled acceleration std, m/s^2.
    pub estimator_accel_noise_m_s2: f64,
    /// Estimator: acceleration-bias random walk, m/s^3.
    pub estimator_bias_noise_m_s3: f64,
    /// Settling time of the sliding core's disturbance trim (`control::surface::DisturbanceTrim`)
    /// inside the boundary layer, s; 0 turns it off (the paper's law). Default 2: slow beside
    /// the attitude loop (the surfaces settle in 0.2-0.3 s) and the 0.1-0.5 s detection window,
    /// so it takes the constant torques of a real airframe (centre of gravity, thrust
    /// coefficients) without hiding a failure; chosen on tuning seeds 1001 and up.
    pub trim_time_constant_s: f64,
    /// Bound of each trim as a multiple of its axis's switching gain K. Default 1: with the
    /// trim the law rejects a constant disturbance up to twice the paper's K.
    pub trim_limit: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        let n = EstimatorNoise::default();
        Self {
            rate_hz: 250.0,
            estimator_position_noise_m: n.position_m,
            estimator_accel_noise_m_s2: n.accel_m_s2,
            estimator_bias_noise_m_s3: n.bias_m_s3,
            trim_time_constant_s: 2.0,
            trim_limit: 1.0,
        }
    }
}

impl ControlConfig {
    pub fn estimator_noise(&self) -> EstimatorNoise {
        EstimatorNoise {
            position_m: self.estimator_position_noise_m,
            accel_m_s2: self.estimator_accel_noise_m_s2,
            bias_m_s3: self.estimator_bias_noise_m_s3,
        }
    }
}

/// Anti-saturation of eq. (53).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AllocationConfig {
    pub eta1: f64,
    pub eta2: f64,
    pub iterations: usize,
    /// Seconds after a newly declared loss during which roll and pitch come before thrust.
    pub recovery_s: f64,
    /// ... and only while the height that costs stays under this, m.
    pub recovery_height_m: f64,
}

impl Default for AllocationConfig {
    fn default() -> Self {
        let a = AntiSaturation::default();
        Self {
            eta1: a.eta1,
            eta2: a.eta2,
            iterations: a.iterations,
            recovery_s: a.recovery_s,
            recovery_height_m: a.recovery_height_m,
        }
    }
}

impl AllocationConfig {
    pub fn anti_saturation(&self) -> AntiSaturation {
        AntiSaturation {
            eta1: self.eta1,
            eta2: self.eta2,
            iterations: self.iterations,
            recovery_s: self.recovery_s,
            recovery_height_m: self.recovery_height_m,
        }
    }
}

/// The paper's experiment (Section 7.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentConfig {
    pub failed_motors_in_order: Vec<usize>,
    pub failure_times_s: Vec<f64>,
    pub metrics_window_s: [f64; 2],
    pub trials_per_strategy: usize,
    pub hover_altitude_m: f64,
    pub square_side_m: f64,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        Self {
            failed_motors_in_order: vec![6, 2, 4, 8],
            failure_times_s: vec![18.28, 25.8, 32.8, 40.8],
            metrics_window_s: [17.0, 45.0],
            trials_per_strategy: 10,
            hover_altitude_m: 1.0,
            square_side_m: 2.0,
        }
    }
}

/// Everything the stack is configured with.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub airframe: Airframe,
    pub gains: Gains,
    pub position: PositionGains,
    pub control: ControlConfig,
    pub allocation: AllocationConfig,
    pub fdi: FdiConfig,
    pub stsmc: StsmcConfig,
    pub multiplexing: MultiplexingConfig,
    pub adaptive: AdaptiveConfig,
    pub experiment: ExperimentConfig,
    pub trajectory: TrajectoryLimits,
    pub sim: SimSection,
    /// The simulated world `sim` was built for (not a field of the file: chosen with
    /// `--world`, default `paper`).
    #[cfg(feature = "sim")]
    #[serde(skip)]
    pub world: World,
}

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

/// Largest configuration file read, bytes: the full configuration is about 5 KiB; a file
/// larger than this is not one (`/dev/zero`, a log given by mistake) and is refused unread.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// The text of a configuration file, at most [`MAX_CONFIG_BYTES`] read.
fn read_bounded(path: &Path) -> Result<String, ConfigError> {
    use std::io::Read;
    let read_error = |source| ConfigError::Read {
        path: path.display().to_string(),
        source,
    };
    let file = std::fs::File::open(path).map_err(read_error)?;
    let mut bytes = Vec::new();
    file.take(MAX_CONFIG_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(read_error)?;
    if bytes.len() as u64 > MAX_CONFIG_BYTES {
        return Err(ConfigError::Invalid {
            path: path.display().to_string(),
            message: format!("larger than {MAX_CONFIG_BYTES} bytes: not a configuration file"),
        });
    }
    String::from_utf8(bytes).map_err(|_| ConfigError::Parse {
        path: path.display().to_string(),
        message: "not UTF-8 text".into(),
    })
}

fn check(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), String> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(format!(
            "{field}: must be a number in [{lo}, {hi}], got {v}"
        ))
    }
}

impl Config {
    /// The paper's setup (`reference/paper-setup.toml`) with our defaults for the rest.
    pub fn paper() -> Self {
        // The file ships with the binary and is covered by a test, so this cannot fail.
        Self::from_toml_str(PAPER_SETUP_TOML, "reference/paper-setup.toml").unwrap_or_default()
    }

    #[cfg(feature = "sim")]
    /// The paper's setup in `world`: `sim` is the world's simulator (`SimConfig::for_world`:
    /// `paper` today's with no plant uncertainty, `realistic` the robustness campaign's).
    pub fn for_world(world: World) -> Self {
        Self::paper().in_world(world)
    }

    #[cfg(feature = "sim")]
    /// This configuration with `world`'s simulator in place of its `[sim]` table.
    pub fn in_world(&self, world: World) -> Self {
        let mut c = self.clone();
        if c.world != world {
            c.sim = SimConfig::for_world(world);
            c.world = world;
        }
        c
    }

    #[cfg(feature = "sim")]
    /// A file applied on top of [`Config::for_world`]: the file's fields replace the world's,
    /// table by table and field by field; what the file leaves out keeps the world's value.
    /// Unknown fields and bad values are refused with their path, as in [`Config::load`].
    pub fn from_toml_str_in_world(
        text: &str,
        path: &str,
        world: World,
    ) -> Result<Self, ConfigError> {
        let parse = |message: String| ConfigError::Parse {
            path: path.to_string(),
            message: message.trim().replace('\n', " "),
        };
        // Parsed on its own first, so that unknown fields and wrong types are reported with
        // the file's own lines and field names.
        toml::from_str::<Config>(text).map_err(|e| parse(e.to_string()))?;
        let file: toml::Table = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let base = Self::for_world(world);
        let mut table = toml::Table::try_from(&base).map_err(|e| parse(e.to_string()))?;
        merge_into(&mut table, file);
        let mut c: Config = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| parse(e.to_string()))?;
        c.world = world;
        c.validate().map_err(|message| ConfigError::Invalid {
            path: path.to_string(),
            message,
        })?;
        Ok(c)
    }

    #[cfg(feature = "sim")]
    /// [`Config::from_toml_str_in_world`] of a file.
    pub fn load_in_world(path: &Path, world: World) -> Result<Self, ConfigError> {
        let text = read_bounded(path)?;
        Self::from_toml_str_in_world(&text, &path.display().to_string(), world)
    }

    pub fn from_toml_str(text: &str, path: &str) -> Result<Self, ConfigError> {
        let c: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_string(),
            message: e.to_string().trim().replace('\n', " "),
        })?;
        c.validate().map_err(|message| ConfigError::Invalid {
            path: path.to_string(),
            message,
        })?;
        Ok(c)
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = read_bounded(path)?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Checks every value, naming the first bad field as `table.field`.
    pub fn validate(&self) -> Result<(), String> {
        self.airframe.validate().map_err(|e| e.to_string())?;
        let g = &self.gains;
        for i in 0..4 {
            // A zero gain leaves its axis without that term: the surface does not converge
            // (lambda, k) or nothing rejects the disturbance (K). Refused, not flown.
            check(&format!("gains.lambda[{i}]"), g.lambda[i], 0.01, 1e4)?;
            check(&format!("gains.k[{i}]"), g.k[i], 0.01, 1e4)?;
            check(&format!("gains.K[{i}]"), g.switching[i], 0.01, 1e4)?;
        }
        check("gains.epsilon", g.epsilon, 1e-6, 1e3)?;
        let p = &self.position;
        check("position.lambda", p.lambda, 0.0, 1e3)?;
        check("position.k", p.k, 0.0, 1e3)?;
        check("position.K", p.switching, 0.0, 1e3)?;
        check("position.epsilon", p.epsilon, 1e-6, 1e3)?;
        check("position.max_tilt_deg", p.max_tilt_deg, 1.0, 60.0)?;
        let c = &self.control;
        check("control.rate_hz", c.rate_hz, 10.0, 10_000.0)?;
        check(
            "control.trim_time_constant_s",
            c.trim_time_constant_s,
            0.0,
            600.0,
        )?;
        check("control.trim_limit", c.trim_limit, 0.0, 10.0)?;
        check(
            "control.estimator_position_noise_m",
            c.estimator_position_noise_m,
            1e-6,
            10.0,
        )?;
        check(
            "control.estimator_accel_noise_m_s2",
            c.estimator_accel_noise_m_s2,
            1e-6,
            1e3,
        )?;
        check(
            "control.estimator_bias_noise_m_s3",
            c.estimator_bias_noise_m_s3,
            0.0,
            1e3,
        )?;
        let a = &self.allocation;
        check("allocation.eta1", a.eta1, 0.0, 10.0)?;
        check("allocation.eta2", a.eta2, 0.01, 1.0)?;
        check("allocation.recovery_s", a.recovery_s, 0.0, 3600.0)?;
        check(
            "allocation.recovery_height_m",
            a.recovery_height_m,
            0.0,
            1000.0,
        )?;
        if a.iterations > 20 {
            return Err(format!(
                "allocation.iterations: must be at most 20, got {}",
                a.iterations
            ));
        }
        self.fdi.validate()?;
        check(
            "multiplexing.max_gain_scale",
            self.multiplexing.max_gain_scale,
            1.0,
            20.0,
        )?;
        check(
            "multiplexing.gain_exponent",
            self.multiplexing.gain_exponent,
            0.0,
            5.0,
        )?;
        let ad = &self.adaptive;
        for i in 0..4 {
            check(&format!("adaptive.gamma[{i}]"), ad.gamma[i], 0.0, 1e3)?;
        }
        check("adaptive.min_ratio", ad.min_ratio, 1e-3, 1.0)?;
        check("adaptive.max_ratio", ad.max_ratio, 1.0, 100.0)?;
        let e = &self.experiment;
        if e.failed_motors_in_order.len() != e.failure_times_s.len() {
            return Err("experiment.failure_times_s: needs one time per motor of experiment.failed_motors_in_order".into());
        }
        for (k, m) in e.failed_motors_in_order.iter().enumerate() {
            if !(1..=8).contains(m) {
                return Err(format!(
                    "experiment.failed_motors_in_order[{k}]: motor {m} is not 1..8"
                ));
            }
        }
        for (k, t) in e.failure_times_s.iter().enumerate() {
            check(&format!("experiment.failure_times_s[{k}]"), *t, 0.0, 1e6)?;
        }
        check(
            "experiment.metrics_window_s[0]",
            e.metrics_window_s[0],
            0.0,
            1e6,
        )?;
        check(
            "experiment.metrics_window_s[1]",
            e.metrics_window_s[1],
            e.metrics_window_s[0],
            1e6,
        )?;
        check(
            "experiment.hover_altitude_m",
            e.hover_altitude_m,
            0.2,
            100.0,
        )?;
        check("experiment.square_side_m", e.square_side_m, 0.1, 1000.0)?;
        if e.trials_per_strategy == 0 {
            return Err("experiment.trials_per_strategy: must be at least 1".into());
        }
        self.trajectory.validate().map_err(|e| e.to_string())?;
        #[cfg(feature = "sim")]
        self.sim.validate().map_err(|e| e.to_string())?;
        Ok(())
    }

    pub fn ftc(&self) -> FtcConfig {
        FtcConfig {
            stsmc: self.stsmc.clone(),
            multiplexing: self.multiplexing.clone(),
            adaptive: self.adaptive.clone(),
        }
    }
}

/// Puts `top`'s values into `base`: tables merge key by key, anything else replaces.
#[cfg(feature = "sim")]
fn merge_into(base: &mut toml::Table, top: toml::Table) {
    for (key, value) in top {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(t)) => merge_into(b, t),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_setup_file_loads_and_is_the_default() {
        let c = Config::from_toml_str(PAPER_SETUP_TOML, "paper").unwrap();
        assert_eq!(c, Config::default());
        assert_eq!(c.airframe, Airframe::paper());
    }

    #[test]
    fn a_misspelt_field_is_named() {
        let err = Config::from_toml_str("[airframe]\nmas_kg = 2.0\n", "f.toml").unwrap_err();
        assert!(err.to_string().contains("mas_kg"), "{err}");
    }

    #[test]
    fn a_bad_value_names_its_table_and_field() {
        let err = Config::from_toml_str("[gains]\nepsilon = -1.0\n", "f.toml").unwrap_err();
        assert!(err.to_string().contains("gains.epsilon"), "{err}");
        let err = Config::from_toml_str("[airframe]\nmass_kg = 0.0\n", "f.toml").unwrap_err();
        assert!(err.to_string().contains("airframe.mass_kg"), "{err}");
        let err = Config::from_toml_str("[fdi]\ncurrent_drop_ratio = 1.5\n", "f.toml").unwrap_err();
        assert!(err.to_string().contains("fdi.current_drop_ratio"), "{err}");
    }

    #[test]
    fn a_wrong_type_is_refused() {
        let err = Config::from_toml_str("[control]\nrate_hz = \"fast\"\n", "f.toml").unwrap_err();
        assert!(err.to_string().contains("rate_hz"), "{err}");
    }

    #[test]
    #[cfg(feature = "sim")]
    fn a_world_round_trips_through_its_table() {
        for world in World::ALL {
            let c = Config::for_world(world);
            let text = toml::to_string(&c).unwrap();
            let back = Config::from_toml_str_in_world(&text, "f.toml", world).unwrap();
            assert_eq!(back, c, "{world}");
        }
    }

    #[test]
    #[cfg(feature = "sim")]
    fn a_file_changes_only_its_fields_of_the_world() {
        let world = World::Realistic;
        let c = Config::from_toml_str_in_world("[sim.imu]\nrate_hz = 200.0\n", "f.toml", world)
            .unwrap();
        let mut expected = Config::for_world(world);
        expected.sim.imu.rate_hz = 200.0;
        assert_eq!(c, expected);
        assert_eq!(c.world, world);
        let c =
            Config::from_toml_str_in_world("[airframe]\nmass_kg = 1.8\n", "f.toml", world).unwrap();
        assert_eq!(c.sim, Config::for_world(world).sim);
        assert_eq!(c.airframe.mass_kg, 1.8);
    }

    #[test]
    #[cfg(feature = "sim")]
    fn on_top_of_a_world_unknown_fields_and_bad_values_are_still_named() {
        let w = World::Realistic;
        let err = Config::from_toml_str_in_world("[sim.imu]\nrate = 2.0\n", "f.toml", w)
            .unwrap_err()
            .to_string();
        assert!(err.contains("rate") && err.contains("f.toml"), "{err}");
        let err = Config::from_toml_str_in_world("[gains]\nepsilon = -1.0\n", "f.toml", w)
            .unwrap_err()
            .to_string();
        assert!(err.contains("gains.epsilon"), "{err}");
    }

    #[test]
    fn a_partial_file_keeps_the_other_defaults() {
        let c = Config::from_toml_str("[airframe]\nmass_kg = 1.8\n", "f.toml").unwrap();
        assert_eq!(c.airframe.mass_kg, 1.8);
        assert_eq!(c.airframe.arm_length_m, 0.23);
        assert_eq!(c.gains, Gains::default());
    }
}
