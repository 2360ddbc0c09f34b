//! Wind: a constant mean plus a first-order Gauss-Markov gust on each earth axis (the
//! first-order shaping filter of a Dryden-like model), `g' = -g / T + sigma sqrt(2 / T) n(t)`,
//! discretised exactly: `g_{k+1} = a g_k + sigma sqrt(1 - a^2) n_k`, `a = exp(-dt / T)`, so the
//! gust's standard deviation is `sigma` at any step size.

use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::config::AeroConfig;

#[derive(Debug, Clone)]
pub struct WindModel {
    mean: Vector3<f64>,
    gust: Vector3<f64>,
    sigma: f64,
    decay: f64,
    drive: f64,
    rng: ChaCha8Rng,
}

impl WindModel {
    /// A wind whose gust starts drawn from its stationary distribution.
    pub fn new(config: &AeroConfig, dt: f64, mut rng: ChaCha8Rng) -> Self {
        let sigma = config.gust_std_m_s;
        let decay = (-dt / config.gust_time_constant_s).exp();
        let mut gust = Vector3::zeros();
        if sigma > 0.0 {
            for k in 0..3 {
                gust[k] = sigma * rng.sample::<f64, _>(StandardNormal);
            }
        }
        WindModel {
            mean: Vector3::from(config.wind_mean_m_s),
            gust,
            sigma,
            decay,
            drive: sigma * (1.0 - decay * decay).sqrt(),
            rng,
        }
    }

    /// Wind velocity now, m/s, earth frame.
    pub fn velocity(&self) -> Vector3<f64> {
        self.mean + self.gust
    }

    /// Advances the gust by one physics step.
    pub fn advance(&mut self) {
        if self.sigma > 0.0 {
            for k in 0..3 {
                let n: f64 = self.rng.sample(StandardNormal);
                self.gust[k] = self.decay * self.gust[k] + self.drive * n;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn gust_has_the_configured_std_and_mean() {
        let cfg = AeroConfig {
            wind_mean_m_s: [1.0, -2.0, 0.0],
            gust_std_m_s: 0.5,
            gust_time_constant_s: 2.0,
            ..AeroConfig::default()
        };
        let dt = 0.01;
        let mut w = WindModel::new(&cfg, dt, ChaCha8Rng::seed_from_u64(7));
        let n = 400_000; // 4000 s, ~1000 correlation times
        let (mut s, mut s2) = (Vector3::zeros(), Vector3::zeros());
        for _ in 0..n {
            w.advance();
            let v = w.velocity();
            s += v;
            s2 += v.component_mul(&v);
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean.component_mul(&mean);
        for k in 0..3 {
            assert!((mean[k] - cfg.wind_mean_m_s[k]).abs() < 0.1, "mean {mean}");
            let std = var[k].sqrt();
            assert!((std - 0.5).abs() < 0.08, "std {std}");
        }
    }

    #[test]
    fn no_gust_means_a_constant_wind() {
        let cfg = AeroConfig {
            wind_mean_m_s: [3.0, 0.0, 0.0],
            ..AeroConfig::default()
        };
        let mut w = WindModel::new(&cfg, 1e-3, ChaCha8Rng::seed_from_u64(1));
        w.advance();
        assert_eq!(w.velocity(), Vector3::new(3.0, 0.0, 0.0));
    }
}
