//! Windows of impact testing: the force window (unity over the pulse, a short cosine taper,
//! zero after) and the exponential response window, with the damping the exponential adds.
//!
//! An exponential window `w(t) = exp(-t / tau)` multiplies a mode's free decay
//! `exp(-zeta w_n t)`, so the windowed record decays with `zeta w_n + 1 / tau`: the measured
//! damping ratio is `zeta + zeta_add` with `zeta_add = 1 / (w_n tau)`. Applying the same
//! exponential to the force keeps H1 an estimate of the system seen with that extra damping,
//! which the modal fit then removes.

/// `exp(-n / (tau fs))` for `n = 0..len`, starting at the trigger.
pub fn exponential(len: usize, tau_s: f64, sample_rate_hz: f64) -> Vec<f64> {
    (0..len)
        .map(|n| (-(n as f64) / (tau_s * sample_rate_hz)).exp())
        .collect()
}

/// Unity for `width` samples from the start, a half-cosine taper over `taper` samples, then 0.
pub fn force(len: usize, width: usize, taper: usize) -> Vec<f64> {
    (0..len)
        .map(|n| {
            if n < width {
                1.0
            } else if n < width + taper {
                let x = (n - width) as f64 / taper as f64;
                0.5 * (1.0 + (std::f64::consts::PI * x).cos())
            } else {
                0.0
            }
        })
        .collect()
}

/// Damping ratio an exponential window of time constant `tau_s` adds to a mode at `freq_hz`.
pub fn added_damping_ratio(freq_hz: f64, tau_s: f64) -> f64 {
    1.0 / (2.0 * std::f64::consts::PI * freq_hz * tau_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A windowed decay `exp(-zeta w t) exp(-t/tau)` decays as `exp(-(zeta + zeta_add) w t)`.
    #[test]
    fn the_exponential_adds_exactly_one_over_omega_tau() {
        let (f, zeta, tau, fs) = (3000.0, 5e-4, 0.02, 51_200.0);
        let w = 2.0 * std::f64::consts::PI * f;
        let win = exponential(4096, tau, fs);
        let n = 4000;
        let t = n as f64 / fs;
        let decayed = (-zeta * w * t).exp() * win[n];
        let predicted = (-(zeta + added_damping_ratio(f, tau)) * w * t).exp();
        assert!((decayed / predicted - 1.0).abs() < 1e-12);
    }
}
