//! Simulated hammer test of a free rotor: half-sine force pulses at the excitation point, the
//! accelerometer's response from the model's free-free modes, noise, double hits and overloads.
//!
//! Each mode responds with its viscous equivalent of the modal loss factor (`zeta = eta / 2`,
//! equal at resonance). The response to a half-sine pulse is evaluated in closed form at four
//! times the sample rate, then both channels pass the same anti-aliasing filter (a 257-tap
//! Blackman-windowed sinc at 0.45 fs, as a DAQ's filter does) and are decimated. Modes above
//! 0.45 of the internal rate are left out; the rigid-body modes are kept (they give the
//! accelerance's mass line).

use super::{Common, Next, SimError, SimOptions, clip};
use crate::config::{ChannelSpec, RigConfig, SimHammer};
use crate::fem::eigen::C64;
use crate::fem::modes::FreeFreeModes;
use crate::rig::RigModel;
use crate::rng::Rng;
use crate::session::{Session, TestKind};
use crate::signal::ChannelRole;
use serde_json::json;
use std::sync::Arc;

/// One force pulse (a hit, or the bounce of a double hit).
#[derive(Clone, Copy, Debug, serde::Serialize)]
struct Pulse {
    start_s: f64,
    duration_s: f64,
    peak_n: f64,
}

#[derive(Clone, Debug, serde::Serialize)]
struct Hit {
    time_s: f64,
    peak_force_n: f64,
    pulse_ms: f64,
    double_hit: bool,
    overload: bool,
}

/// A mode as the simulator integrates it.
#[derive(Clone, Debug)]
struct SimMode {
    /// Pole `-zeta w + j w_d`.
    pole: C64,
    /// Damped natural frequency.
    wd: f64,
    /// `phi_response * phi_excitation`.
    participation: f64,
    /// Advance over one sample, `e^{pole / fs}`.
    step: C64,
    /// Sum of finished pulses' contributions, `sum A e^{pole (t - t_p)} I(T)`.
    state: C64,
}

/// Internal oversampling of the hammer simulation.
const OVERSAMPLE: usize = 4;
/// Anti-aliasing filter length at the internal rate (odd: a whole-sample delay of 32 outputs).
const AA_TAPS: usize = 257;

pub struct HammerSim {
    pub(super) common: Common,
    /// Anti-aliasing filter at the internal rate.
    fir: Vec<f64>,
    /// The last `AA_TAPS` internal samples of force and acceleration (ring buffers).
    hist_force: Vec<f64>,
    hist_accel: Vec<f64>,
    hist_pos: usize,
    /// Index of the next internal sample to compute (starts before 0 by the filter delay).
    next_internal: i64,
    channels: Vec<ChannelSpec>,
    force_range: f64,
    accel_range: f64,
    force_noise: f64,
    accel_noise: f64,
    modes: Vec<SimMode>,
    /// Direct term: sum of participations of the kept modes, rigid ones included.
    direct: f64,
    pulses: Vec<Pulse>,
    hits: Vec<Hit>,
    /// Index of the first pulse not yet finished.
    next_pulse: usize,
    total_samples: u64,
    rng: Rng,
    exc_mm: f64,
    resp_mm: f64,
    truth_modes: Vec<(f64, f64)>,
    /// The model of the simulated rig (the config with the effects added).
    model: Arc<RigModel>,
}

impl HammerSim {
    pub(super) fn new(
        config: &RigConfig,
        model: Arc<RigModel>,
        options: &SimOptions,
        common: Common,
    ) -> Result<Self, SimError> {
        let setup = |message: String| SimError::Setup {
            rig: config.rig.name.clone(),
            message,
        };
        let test = config
            .test
            .as_ref()
            .ok_or_else(|| setup("no [test] section".into()))?;
        let point = |name: Option<&String>, what: &str| -> Result<f64, SimError> {
            let name = name.ok_or_else(|| setup(format!("test.{what} is not set")))?;
            config
                .point_mm(name)
                .ok_or_else(|| setup(format!("{what} '{name}' is not a measurement point")))
        };
        let exc_mm = point(
            options
                .excitation_point
                .as_ref()
                .or(test.excitation_point.as_ref()),
            "excitation_point",
        )?;
        let resp_mm = point(
            options
                .response_point
                .as_ref()
                .or(test.response_point.as_ref()),
            "response_point",
        )?;
        let mut hammer: SimHammer = config
            .simulator
            .as_ref()
            .and_then(|s| s.hammer.clone())
            .ok_or_else(|| setup("the config has no [simulator.hammer] section".into()))?;
        if let Some(h) = options.hits {
            // the same range as the config's simulator.hammer.hits
            if !(1..=10_000).contains(&h) {
                return Err(setup(format!(
                    "--hits: {h} is outside 1 to 10000 (as simulator.hammer.hits)"
                )));
            }
            hammer.hits = h;
        }
        if let Some(r) = options.double_hit_rate {
            hammer.double_hit_rate = r;
        }
        if let Some(r) = options.overload_rate {
            hammer.overload_rate = r;
        }
        let force = config
            .channel(ChannelRole::Force)
            .ok_or_else(|| setup("no channel with role = \"force\"".into()))?
            .clone();
        let accel = config
            .channel(ChannelRole::Response)
            .ok_or_else(|| setup("no channel with role = \"response\"".into()))?
            .clone();
        let rotor = model.free_rotor();
        let node = |mm: f64| {
            rotor
                .node_at(mm * 1e-3)
                .ok_or_else(|| setup(format!("no model node at {mm} mm")))
        };
        let (exc_dof, resp_dof) = (2 * node(exc_mm)?, 2 * node(resp_mm)?);
        let ff = FreeFreeModes::of(&rotor).map_err(|source| SimError::Model {
            rig: config.rig.name.clone(),
            source,
        })?;
        let fs = common.sample_rate_hz;
        let fs_internal = fs * OVERSAMPLE as f64;
        let mut modes = Vec::new();
        let mut direct = 0.0;
        let mut truth_modes = Vec::new();
        for r in 0..ff.freqs_hz.len() {
            let f = ff.freqs_hz[r];
            if f > 0.45 * fs_internal {
                continue;
            }
            let pp = ff.shapes[(resp_dof, r)] * ff.shapes[(exc_dof, r)];
            direct += pp;
            if r < ff.rigid_count {
                continue;
            }
            let w = 2.0 * std::f64::consts::PI * f;
            let given = &hammer.modal_damping_ratios;
            let zeta = match given.get(r - ff.rigid_count).or(given.last()) {
                Some(&z) => z,
                None => 0.5 * ff.modal_loss_factors[r],
            };
            let wd = w * (1.0 - zeta * zeta).sqrt();
            let pole = C64::new(-zeta * w, wd);
            if f < 0.45 * fs {
                truth_modes.push((f, zeta));
            }
            modes.push(SimMode {
                pole,
                wd,
                participation: pp,
                step: (pole / fs_internal).exp(),
                state: C64::new(0.0, 0.0),
            });
        }
        let mut rng = Rng::fork(common.seed, 1);
        let mut pulses = Vec::new();
        let mut hits = Vec::new();
        let mut t = 0.25;
        for _ in 0..hammer.hits {
            let overload = rng.chance(hammer.overload_rate);
            let double_hit = rng.chance(hammer.double_hit_rate);
            let peak = if overload {
                force.range * rng.range(1.15, 1.6)
            } else {
                rng.range(hammer.peak_force_n[0], hammer.peak_force_n[1])
            };
            let duration = hammer.pulse_ms * 1e-3 * rng.range(0.95, 1.05);
            pulses.push(Pulse {
                start_s: t,
                duration_s: duration,
                peak_n: peak,
            });
            if double_hit {
                let gap = rng.range(0.8e-3, 2.5e-3);
                pulses.push(Pulse {
                    start_s: t + duration + gap,
                    duration_s: duration,
                    peak_n: peak * rng.range(0.05, 0.3),
                });
            }
            hits.push(Hit {
                time_s: t,
                peak_force_n: peak,
                pulse_ms: duration * 1e3,
                double_hit,
                overload,
            });
            t += rng.range(hammer.spacing_s[0], hammer.spacing_s[1]);
        }
        // the last response decays for at least one more spacing
        let end_s = t + hammer.spacing_s[0].max(0.5);
        let half = (AA_TAPS / 2) as f64;
        let cutoff = 0.45 / OVERSAMPLE as f64; // cycles per internal sample
        let mut fir: Vec<f64> = (0..AA_TAPS)
            .map(|k| {
                let x = k as f64 - half;
                let sinc = if x == 0.0 {
                    2.0 * cutoff
                } else {
                    (2.0 * std::f64::consts::PI * cutoff * x).sin() / (std::f64::consts::PI * x)
                };
                let w = 2.0 * std::f64::consts::PI * k as f64 / (AA_TAPS - 1) as f64;
                sinc * (0.42 - 0.5 * w.cos() + 0.08 * (2.0 * w).cos())
            })
            .collect();
        let gain: f64 = fir.iter().sum();
        fir.iter_mut().for_each(|h| *h /= gain);
        Ok(Self {
            fir,
            hist_force: vec![0.0; AA_TAPS],
            hist_accel: vec![0.0; AA_TAPS],
            hist_pos: 0,
            next_internal: -((AA_TAPS / 2) as i64),
            channels: vec![force.clone(), accel.clone()],
            force_range: force.range,
            accel_range: accel.range,
            force_noise: force.noise_rms,
            accel_noise: accel.noise_rms,
            modes,
            direct,
            pulses,
            hits,
            next_pulse: 0,
            total_samples: (end_s * fs).ceil() as u64,
            rng: Rng::fork(common.seed, 2),
            exc_mm,
            resp_mm,
            truth_modes,
            model,
            common,
        })
    }

    pub fn channels(&self) -> &[ChannelSpec] {
        &self.channels
    }

    pub fn session(&self) -> Session {
        self.common
            .session(TestKind::Hammer, Some(self.exc_mm), Some(self.resp_mm))
    }

    pub fn duration_s(&self) -> f64 {
        self.total_samples as f64 / self.common.sample_rate_hz
    }

    pub fn truth(&self) -> Result<serde_json::Value, SimError> {
        Ok(json!({
            "test": "hammer",
            "rig": self.common.rig,
            "seed": self.common.seed,
            "effects": self.common.effects,
            "excitation_point_mm": self.exc_mm,
            "response_point_mm": self.resp_mm,
            "sample_rate_hz": self.common.sample_rate_hz,
            "duration_s": self.duration_s(),
            "rotor_mass_kg": self.model.rotor_mass_kg(),
            "modes": self.truth_modes.iter().map(|&(f, z)| json!({"freq_hz": f, "damping_ratio": z})).collect::<Vec<_>>(),
            "hits": self.hits,
            "model": "modal sum of the free-free modes below 0.45 fs, viscous zeta = eta/2, rigid modes included",
        }))
    }

    /// Force and modal accelerations of the pulse `p` at time `t` (it has started).
    fn pulse_terms(&self, p: &Pulse, t: f64, accel: &mut f64) -> f64 {
        let tau = t - p.start_s;
        let beta = std::f64::consts::PI / p.duration_s;
        let u = tau.min(p.duration_s);
        let force = if tau < p.duration_s {
            p.peak_n * (beta * tau).sin()
        } else {
            0.0
        };
        for m in &self.modes {
            let i = integral(m.pole, beta, u);
            let z = (m.pole * tau).exp() * i * p.peak_n;
            *accel += m.participation * (m.pole * m.pole * z).im / m.wd;
        }
        force
    }

    pub(super) fn next_block(&mut self) -> Option<crate::proto::SampleBlock> {
        let n = match self.common.next(self.total_samples) {
            Next::Ready(b) => return Some(b),
            Next::Done => return None,
            Next::Generate(n) => n,
        };
        let fs_internal = self.common.sample_rate_hz * OVERSAMPLE as f64;
        let mut bufs = [Vec::with_capacity(n), Vec::with_capacity(n)];
        for k in 0..n {
            let out_index = (self.common.produced + k as u64) as i64;
            // the filter is centred on the output sample: compute up to half its length ahead
            let newest = OVERSAMPLE as i64 * out_index + (AA_TAPS / 2) as i64;
            while self.next_internal <= newest {
                let t = self.next_internal as f64 / fs_internal;
                let (force, accel) = self.internal_sample(t);
                self.hist_pos = (self.hist_pos + 1) % AA_TAPS;
                self.hist_force[self.hist_pos] = force;
                self.hist_accel[self.hist_pos] = accel;
                self.next_internal += 1;
            }
            let (mut force, mut accel) = (0.0, 0.0);
            for (j, h) in self.fir.iter().enumerate() {
                let at = (self.hist_pos + AA_TAPS - j) % AA_TAPS;
                force += h * self.hist_force[at];
                accel += h * self.hist_accel[at];
            }
            let f_meas = force + self.force_noise * self.rng.normal();
            let a_meas = accel + self.accel_noise * self.rng.normal();
            bufs[0].push(clip(f_meas, self.force_range));
            bufs[1].push(clip(a_meas, self.accel_range));
        }
        let channels = self.channels.clone();
        self.common.push(&channels, &mut bufs);
        self.common.pop()
    }
}

impl HammerSim {
    /// True force and acceleration at internal time `t` (before 0: nothing yet).
    fn internal_sample(&mut self, t: f64) -> (f64, f64) {
        if t < 0.0 {
            return (0.0, 0.0);
        }
        // retire pulses that ended before t into the modal states
        while let Some(p) = self.pulses.get(self.next_pulse).copied() {
            if t < p.start_s + p.duration_s {
                break;
            }
            let beta = std::f64::consts::PI / p.duration_s;
            for m in &mut self.modes {
                m.state += (m.pole * (t - p.start_s)).exp()
                    * integral(m.pole, beta, p.duration_s)
                    * p.peak_n;
            }
            self.next_pulse += 1;
        }
        let mut accel = 0.0;
        let mut force = 0.0;
        for p in self.pulses[self.next_pulse..].iter() {
            if p.start_s > t {
                break;
            }
            force += self.pulse_terms(p, t, &mut accel);
        }
        for m in &mut self.modes {
            accel += m.participation * (m.pole * m.pole * m.state).im / m.wd;
            m.state *= m.step;
        }
        (force, accel + self.direct * force)
    }
}

/// `I(u) = int_0^u e^{-s p} sin(beta s) ds`, closed form.
fn integral(pole: C64, beta: f64, u: f64) -> C64 {
    let e = (-pole * u).exp();
    let (s, c) = (beta * u).sin_cos();
    (e * (-pole * s - c * beta) + beta) / (pole * pole + beta * beta)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed-form pulse response of one mode against a fine Runge-Kutta integration of
    /// `q'' + 2 zeta w q' + w^2 q = f(t)`.
    #[test]
    fn pulse_response_matches_direct_integration() {
        let (w, zeta, dur, peak): (f64, f64, f64, f64) =
            (2.0 * std::f64::consts::PI * 3000.0, 0.01, 2e-4, 100.0);
        let wd = w * (1.0 - zeta * zeta).sqrt();
        let pole = C64::new(-zeta * w, wd);
        let beta = std::f64::consts::PI / dur;
        let f = |t: f64| {
            if (0.0..dur).contains(&t) {
                peak * (beta * t).sin()
            } else {
                0.0
            }
        };
        let accel_closed = |t: f64| {
            let u = t.min(dur);
            let z = (pole * t).exp() * integral(pole, beta, u) * peak;
            f(t) + (pole * pole * z).im / wd
        };
        let h = 1e-8;
        let (mut q, mut v, mut t) = (0.0f64, 0.0f64, 0.0f64);
        let acc = |t: f64, q: f64, v: f64| f(t) - 2.0 * zeta * w * v - w * w * q;
        let mut worst: f64 = 0.0;
        let mut scale: f64 = 0.0;
        while t < 1e-3 {
            let k1 = (v, acc(t, q, v));
            let k2 = (
                v + 0.5 * h * k1.1,
                acc(t + 0.5 * h, q + 0.5 * h * k1.0, v + 0.5 * h * k1.1),
            );
            let k3 = (
                v + 0.5 * h * k2.1,
                acc(t + 0.5 * h, q + 0.5 * h * k2.0, v + 0.5 * h * k2.1),
            );
            let k4 = (v + h * k3.1, acc(t + h, q + h * k3.0, v + h * k3.1));
            q += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            v += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            t += h;
            let a = acc(t, q, v);
            scale = scale.max(a.abs());
            worst = worst.max((a - accel_closed(t)).abs());
        }
        assert!(worst / scale < 1e-6, "relative error {}", worst / scale);
    }
}
