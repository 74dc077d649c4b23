//! Simulated spin-up of the supported machine: a speed profile, the tacho square wave, and the
//! case accelerometer's response to the residual unbalance (1X), a 2X load and broadband
//! forcing, all through the supported model.
//!
//! The case is a rigid mass (`rig.case_mass_kg`) that receives the force the mounts transmit:
//! `a = F / m_case`. The 1X and 2X responses are quasi-static in speed (the ramps are slow
//! against the supports' time constants); the 1X and 2X transfers are tabulated every 100 rpm
//! and interpolated. The broadband force (white, on the active part's centre, in x) passes
//! through the transmitted-force transfer tabulated every 10 Hz up to 10 kHz and every
//! 2500 rpm, by overlap-save filtering in blocks of 4096 samples.

use super::{Common, Next, SimError, clip};
use crate::config::{ChannelSpec, ProfileStep, SimRunup};
use crate::fem::campbell::Campbell;
use crate::fem::eigen::C64;
use crate::fem::response::transmitted_forces;
use crate::fem::supported::{Fidelity, SupportedRotor};
use crate::rig::{RPM, RigModel};
use crate::rng::Rng;
use crate::session::{Session, TestKind};
use crate::signal::ChannelRole;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use serde_json::json;
use std::collections::VecDeque;
use std::f64::consts::PI;
use std::sync::Arc;

const ONE_X_STEP_RPM: f64 = 100.0;
const BROADBAND_STEP_RPM: f64 = 2500.0;
const BROADBAND_DF_HZ: f64 = 10.0;
const BROADBAND_MAX_HZ: f64 = 10_000.0;
const OLS_HOP: usize = 4096;
const OLS_FFT: usize = 2 * OLS_HOP;

/// Piece of the speed profile with constant acceleration.
#[derive(Clone, Copy, Debug, serde::Serialize)]
struct Segment {
    start_s: f64,
    duration_s: f64,
    start_speed_rad_s: f64,
    accel_rad_s2: f64,
    start_angle_rad: f64,
}

struct Profile {
    segments: Vec<Segment>,
    duration_s: f64,
    max_speed_rad_s: f64,
}

impl Profile {
    fn new(r: &SimRunup) -> Self {
        let mut segments = Vec::new();
        let (mut t, mut w, mut angle) = (0.0, r.start_rpm * RPM, 0.0);
        let mut max_speed: f64 = w;
        for step in &r.profile {
            let (dur, accel) = match *step {
                ProfileStep::Ramp {
                    ramp_to_rpm,
                    rate_rad_s2,
                } => {
                    let target = ramp_to_rpm * RPM;
                    (
                        (target - w).abs() / rate_rad_s2,
                        rate_rad_s2.copysign(target - w),
                    )
                }
                ProfileStep::Hold { hold_s } => (hold_s, 0.0),
            };
            segments.push(Segment {
                start_s: t,
                duration_s: dur,
                start_speed_rad_s: w,
                accel_rad_s2: accel,
                start_angle_rad: angle,
            });
            angle += w * dur + 0.5 * accel * dur * dur;
            w += accel * dur;
            t += dur;
            max_speed = max_speed.max(w);
        }
        Self {
            segments,
            duration_s: t,
            max_speed_rad_s: max_speed,
        }
    }

    /// Speed (rad/s) and shaft angle (rad) at `t`.
    fn at(&self, t: f64) -> (f64, f64) {
        let i = self
            .segments
            .partition_point(|s| s.start_s <= t)
            .saturating_sub(1);
        match self.segments.get(i) {
            None => (0.0, 0.0),
            Some(s) => {
                let tau = (t - s.start_s).clamp(0.0, s.duration_s);
                let w = s.start_speed_rad_s + s.accel_rad_s2 * tau;
                let extra = (t - s.start_s - tau).max(0.0) * w;
                (
                    w,
                    s.start_angle_rad
                        + s.start_speed_rad_s * tau
                        + 0.5 * s.accel_rad_s2 * tau * tau
                        + extra,
                )
            }
        }
    }
}

/// Complex table over an evenly spaced axis, interpolated linearly.
struct Table {
    step: f64,
    values: Vec<C64>,
}

impl Table {
    fn at(&self, x: f64) -> C64 {
        let pos = (x / self.step).max(0.0);
        let i = (pos.floor() as usize).min(self.values.len().saturating_sub(2));
        let frac = (pos - i as f64).clamp(0.0, 1.0);
        match (self.values.get(i), self.values.get(i + 1)) {
            (Some(&a), Some(&b)) => a + (b - a) * frac,
            (Some(&a), None) => a,
            _ => C64::new(0.0, 0.0),
        }
    }
}

pub struct RunupSim {
    pub(super) common: Common,
    channels: Vec<ChannelSpec>,
    roles: Vec<ChannelRole>,
    profile: Profile,
    settings: SimRunup,
    one_x: Table,
    two_x: Table,
    /// Broadband x-transfer (m/s^2 per N) per speed step, per frequency step.
    broadband: Vec<Vec<C64>>,
    broadband_force_n: f64,
    total_samples: u64,
    rng_tacho: Rng,
    rng_noise: Rng,
    rng_force: Rng,
    dropout_until_s: f64,
    broadband_out: VecDeque<f64>,
    ols_history: Vec<f64>,
    fft: Arc<dyn RealToComplex<f64>>,
    ifft: Arc<dyn ComplexToReal<f64>>,
    ols_in: Vec<f64>,
    ols_spec: Vec<C64>,
    ols_out: Vec<f64>,
    /// The rotor's unbalance with the masses on its planes (what a balancing should find).
    unbalance_planes: Vec<serde_json::Value>,
    /// The rotor's own unbalance, without them.
    rotor_planes: Vec<serde_json::Value>,
    /// The trial mass, as `spinrig balance` reads it from the session metadata.
    trial_mass: Option<String>,
    /// The model of the simulated rig (the config with the effects added).
    model: Arc<RigModel>,
    pulses_per_rev: u32,
}

impl RunupSim {
    pub(super) fn new(model: Arc<RigModel>, common: Common) -> Result<Self, SimError> {
        let config = &model.config;
        let rig = config.rig.name.clone();
        let setup = |message: &str| SimError::Setup {
            rig: rig.clone(),
            message: message.to_string(),
        };
        let model_err = |source| SimError::Model {
            rig: rig.clone(),
            source,
        };
        let settings = config
            .simulator
            .as_ref()
            .and_then(|s| s.runup.clone())
            .ok_or_else(|| setup("the config has no [simulator.runup] section"))?;
        let case_mass = config
            .rig
            .case_mass_kg
            .ok_or_else(|| setup("rig.case_mass_kg is required for a run-up"))?;
        let mut channels = Vec::new();
        let mut roles = Vec::new();
        for c in &config.channels {
            if matches!(c.role, ChannelRole::Tacho | ChannelRole::Response) {
                channels.push(c.clone());
                roles.push(c.role);
            }
        }
        let supported = model
            .supported
            .as_ref()
            .ok_or_else(|| setup("a run-up needs supports"))?;
        let (_, loads) = model
            .unbalance(crate::rig::Arrangement::Static)
            .ok_or_else(|| setup("a run-up needs [unbalance] and rig.max_speed_rpm"))?;
        // residual unbalance at random angles in its planes (deterministic for the seed)
        let mut rng = Rng::fork(common.seed, 10);
        let drawn: Vec<(usize, f64, f64)> = loads
            .iter()
            .map(|u| (u.node, u.amount_kg_m, rng.range(0.0, 2.0 * PI)))
            .collect();
        let two_x_angles: Vec<f64> = drawn.iter().map(|_| rng.range(0.0, 2.0 * PI)).collect();
        let rotor = rotor_unbalance(config, &settings, &drawn)
            .map_err(|m| setup(&format!("simulator.runup.{m}")))?;
        let planes: Vec<(usize, f64, f64)> =
            match settings.unbalance.is_none() && settings.masses.is_empty() {
                // the drawn default as it is
                true => drawn.clone(),
                false => drawn
                    .iter()
                    .zip(&rotor.total)
                    .map(|(&(n, _, _), u)| (n, u.norm(), u.arg().rem_euclid(2.0 * PI)))
                    .collect(),
            };
        let profile = Profile::new(&settings);
        let fid = Fidelity::Reduced;
        let n_one = (profile.max_speed_rad_s / (ONE_X_STEP_RPM * RPM)).ceil() as usize + 2;
        let mut one = Vec::with_capacity(n_one);
        let mut two = Vec::with_capacity(n_one);
        let mut solver = supported.system(fid).harmonic_solver();
        for i in 0..n_one {
            let w = i as f64 * ONE_X_STEP_RPM * RPM;
            let l1: Vec<(usize, C64)> = planes
                .iter()
                .map(|&(n, u, a)| (n, C64::from_polar(w * w * u, a)))
                .collect();
            let l2: Vec<(usize, C64)> = drawn
                .iter()
                .zip(&two_x_angles)
                .map(|(&(n, u, _), &a)| {
                    (
                        n,
                        C64::from_polar(4.0 * w * w * u * settings.two_x_unbalance_ratio, a),
                    )
                })
                .collect();
            if w == 0.0 {
                one.push(C64::new(0.0, 0.0));
                two.push(C64::new(0.0, 0.0));
                continue;
            }
            let mut force = |loads: &[(usize, C64)], freq_rad_s: f64| {
                transmitted_forces(&mut solver, supported, fid, &[loads], freq_rad_s, w)
                    .map(|f| f[0] / case_mass)
                    .map_err(model_err)
            };
            one.push(force(&l1, w)?);
            two.push(force(&l2, 2.0 * w)?);
        }
        let centre = config
            .active_part
            .as_ref()
            .map_or(config.shaft_length_mm() / 2.0, |a| {
                a.start_mm + a.length_mm / 2.0
            });
        let node = supported
            .rotor
            .node_at(centre * 1e-3)
            .or_else(|| supported.rotor.node_at(0.0))
            .ok_or_else(|| setup("no node for the broadband force"))?;
        let broadband = if settings.broadband_force_n > 0.0 {
            broadband_table(
                supported,
                node,
                profile.max_speed_rad_s,
                case_mass,
                common.sample_rate_hz,
            )
            .map_err(model_err)?
        } else {
            Vec::new()
        };
        let mut planner = RealFftPlanner::<f64>::new();
        let fft = planner.plan_fft_forward(OLS_FFT);
        let ifft = planner.plan_fft_inverse(OLS_FFT);
        let ols_spec = fft.make_output_vec();
        let plane_json = |n: usize, u: f64, a: f64| json!({"position_mm": supported.rotor.node_z_m[n] * 1e3, "amount_g_mm": u * 1e6, "angle_deg": a.to_degrees()});
        let unbalance_planes = planes
            .iter()
            .map(|&(n, u, a)| plane_json(n, u, a))
            .collect();
        let rotor_planes = drawn
            .iter()
            .zip(&rotor.own)
            .map(|(&(n, _, _), &u)| plane_json(n, u.norm(), u.arg().rem_euclid(2.0 * PI)))
            .collect();
        Ok(Self {
            total_samples: (profile.duration_s * common.sample_rate_hz).ceil() as u64,
            channels,
            roles,
            broadband_force_n: settings.broadband_force_n,
            one_x: Table {
                step: ONE_X_STEP_RPM * RPM,
                values: one,
            },
            two_x: Table {
                step: ONE_X_STEP_RPM * RPM,
                values: two,
            },
            broadband,
            profile,
            settings,
            rng_tacho: Rng::fork(common.seed, 11),
            rng_noise: Rng::fork(common.seed, 12),
            rng_force: Rng::fork(common.seed, 13),
            dropout_until_s: -1.0,
            broadband_out: VecDeque::new(),
            ols_history: vec![0.0; OLS_FFT - OLS_HOP],
            ols_in: fft.make_input_vec(),
            ols_out: ifft.make_output_vec(),
            ols_spec,
            fft,
            ifft,
            unbalance_planes,
            rotor_planes,
            trial_mass: rotor.trial,
            pulses_per_rev: config
                .channel(ChannelRole::Tacho)
                .map_or(1, |c| c.pulses_per_rev),
            model: Arc::clone(&model),
            common,
        })
    }

    pub fn channels(&self) -> &[ChannelSpec] {
        &self.channels
    }

    pub fn session(&self) -> Session {
        let mut s = self.common.session(TestKind::Runup, None, None);
        if let Some(t) = &self.trial_mass {
            s.extra
                .insert(crate::balance::runs::TRIAL_MASS_KEY.into(), t.clone());
        }
        s
    }

    pub fn duration_s(&self) -> f64 {
        self.total_samples as f64 / self.common.sample_rate_hz
    }

    pub fn truth(&self) -> Result<serde_json::Value, SimError> {
        let rig = self.common.rig.clone();
        let model_err = |source| SimError::Model {
            rig: rig.clone(),
            source,
        };
        let model = &self.model;
        let mut criticals = Vec::new();
        if let Some(s) = &model.supported {
            let top = self.profile.max_speed_rad_s.max(1.0) * 1.05;
            let speeds: Vec<f64> = (0..=80).map(|i| top * i as f64 / 80.0).collect();
            // only the critical speeds are asked for: the branches that reach the 1X line
            let c =
                Campbell::sweep_tracked(s, Fidelity::Reduced, &speeds, 0.0).map_err(model_err)?;
            for cs in c.critical_speeds(s).map_err(model_err)? {
                criticals.push(json!({
                    "speed_rpm": cs.speed_rpm(),
                    "whirl": format!("{:?}", cs.whirl).to_lowercase(),
                    "kind": format!("{:?}", cs.kind),
                    "damping_ratio": cs.damping_ratio,
                }));
            }
        }
        // peaks of the 1X case acceleration over the profile's speed range
        let mut peaks = Vec::new();
        let v = &self.one_x.values;
        for i in 1..v.len().saturating_sub(1) {
            if v[i].norm() > v[i - 1].norm() && v[i].norm() >= v[i + 1].norm() {
                // parabolic refinement of the peak on the 100 rpm grid
                let (a, b, c) = (v[i - 1].norm(), v[i].norm(), v[i + 1].norm());
                let d = 0.5 * (a - c) / (a - 2.0 * b + c);
                peaks.push(json!({
                    "speed_rpm": (i as f64 + d) * ONE_X_STEP_RPM,
                    "amplitude_m_s2": b,
                }));
            }
        }
        Ok(json!({
            "test": "runup",
            "rig": self.common.rig,
            "seed": self.common.seed,
            "effects": self.common.effects,
            "sample_rate_hz": self.common.sample_rate_hz,
            "duration_s": self.duration_s(),
            "profile": self.profile.segments,
            "max_speed_rpm": self.profile.max_speed_rad_s / RPM,
            "unbalance_planes": self.unbalance_planes,
            "rotor_unbalance_planes": self.rotor_planes,
            "critical_speeds": criticals,
            "one_x_case_accel_peaks": peaks,
            "tacho": "rising edge at shaft angle 0; 1X phase is relative to it",
        }))
    }

    fn broadband_chunk(&mut self, t_mid: f64) {
        let n_hist = OLS_FFT - OLS_HOP;
        for k in 0..OLS_HOP {
            let x = self.broadband_force_n * self.rng_force.normal();
            self.ols_in[n_hist + k] = x;
        }
        self.ols_in[..n_hist].copy_from_slice(&self.ols_history);
        self.ols_history
            .copy_from_slice(&self.ols_in[OLS_HOP..OLS_HOP + n_hist]);
        if self
            .fft
            .process(&mut self.ols_in, &mut self.ols_spec)
            .is_err()
        {
            self.broadband_out.extend(std::iter::repeat_n(0.0, OLS_HOP));
            return;
        }
        // ols_in was used as scratch by the FFT: restore the history part for the next chunk
        let (w, _) = self.profile.at(t_mid);
        let pos = w / (BROADBAND_STEP_RPM * RPM);
        let i = (pos.floor() as usize).min(self.broadband.len().saturating_sub(2));
        let frac = (pos - i as f64).clamp(0.0, 1.0);
        let df = self.common.sample_rate_hz / OLS_FFT as f64;
        for (k, bin) in self.ols_spec.iter_mut().enumerate() {
            let f = k as f64 * df;
            let fp = f / BROADBAND_DF_HZ;
            let j = fp.floor() as usize;
            let g = fp - j as f64;
            let at = |row: &Vec<C64>| match (row.get(j), row.get(j + 1)) {
                (Some(&a), Some(&b)) => a + (b - a) * g,
                _ => C64::new(0.0, 0.0),
            };
            let h = match (self.broadband.get(i), self.broadband.get(i + 1)) {
                (Some(a), Some(b)) => at(a) + (at(b) - at(a)) * frac,
                (Some(a), None) => at(a),
                _ => C64::new(0.0, 0.0),
            };
            *bin *= h / OLS_FFT as f64;
        }
        if self
            .ifft
            .process(&mut self.ols_spec, &mut self.ols_out)
            .is_err()
        {
            self.broadband_out.extend(std::iter::repeat_n(0.0, OLS_HOP));
            return;
        }
        self.broadband_out.extend(&self.ols_out[n_hist..]);
    }

    pub(super) fn next_block(&mut self) -> Option<crate::proto::SampleBlock> {
        let n = match self.common.next(self.total_samples) {
            Next::Ready(b) => return Some(b),
            Next::Done => return None,
            Next::Generate(n) => n,
        };
        let fs = self.common.sample_rate_hz;
        let mut bufs: Vec<Vec<f32>> = self
            .channels
            .iter()
            .map(|_| Vec::with_capacity(n))
            .collect();
        let rise_s = self.settings.tacho_rise_time_us * 1e-6 / 0.8;
        for k in 0..n {
            let t = (self.common.produced + k as u64) as f64 / fs;
            let (w, angle) = self.profile.at(t);
            let phase = C64::from_polar(1.0, angle);
            let accel_1x = (self.one_x.at(w) * phase).re;
            let accel_2x = (self.two_x.at(w) * phase * phase).re;
            if self.broadband_out.is_empty() && !self.broadband.is_empty() {
                self.broadband_chunk(t + 0.5 * OLS_HOP as f64 / fs);
            }
            let accel_bb = self.broadband_out.pop_front().unwrap_or(0.0);
            let tacho = self.tacho(t, w, angle, fs, rise_s);
            for (c, (spec, buf)) in self
                .roles
                .iter()
                .zip(self.channels.iter().zip(bufs.iter_mut()))
            {
                let noise = spec.noise_rms * self.rng_noise.normal();
                let x = match c {
                    ChannelRole::Tacho => tacho,
                    _ => accel_1x + accel_2x + accel_bb,
                };
                buf.push(clip(x + noise, spec.range));
            }
        }
        let channels = self.channels.clone();
        self.common.push(&channels, &mut bufs);
        self.common.pop()
    }

    /// Tacho voltage: 0/5 V, high for `tacho_duty` of each mark's share of a revolution from
    /// angle 0, linear edges.
    fn tacho(&mut self, t: f64, w: f64, angle: f64, fs: f64, rise_s: f64) -> f64 {
        let s = &self.settings;
        if self.rng_tacho.chance(s.tacho_dropouts_per_s / fs) {
            self.dropout_until_s = t + s.tacho_dropout_s;
        }
        // `pulses_per_rev` marks, the first at angle 0
        let ppr = f64::from(self.pulses_per_rev);
        let frac = (angle * ppr / (2.0 * PI)).rem_euclid(1.0);
        let mut v = if w <= 0.0 {
            if frac < s.tacho_duty { 5.0 } else { 0.0 }
        } else {
            let period = 2.0 * PI / (w * ppr);
            if frac < s.tacho_duty {
                5.0 * (frac * period / rise_s).min(1.0)
            } else {
                5.0 * (1.0 - ((frac - s.tacho_duty) * period / rise_s).min(1.0))
            }
        };
        if t < self.dropout_until_s {
            v = 0.0;
        }
        if self.rng_tacho.chance(s.tacho_glitches_per_s / fs) {
            v = 5.0 - v;
        }
        v
    }
}

/// Case acceleration in x per newton of force in x on `node`, per speed step, per frequency
/// step: `(T(f) + conj(T(-f))) / 2 / m_case`.
fn broadband_table(
    model: &SupportedRotor,
    node: usize,
    max_speed_rad_s: f64,
    case_mass_kg: f64,
    sample_rate_hz: f64,
) -> Result<Vec<Vec<C64>>, crate::fem::FemError> {
    let f_max = BROADBAND_MAX_HZ.min(0.45 * sample_rate_hz);
    let nf = (f_max / BROADBAND_DF_HZ).floor() as usize + 1;
    let ns = (max_speed_rad_s / (BROADBAND_STEP_RPM * RPM)).ceil() as usize + 2;
    let one: [&[(usize, C64)]; 1] = [&[(node, C64::new(1.0, 0.0))]];
    let mut solver = model.system(Fidelity::Reduced).harmonic_solver();
    (0..ns)
        .map(|i| {
            let speed = i as f64 * BROADBAND_STEP_RPM * RPM;
            (0..nf)
                .map(|j| {
                    let w = 2.0 * PI * j as f64 * BROADBAND_DF_HZ;
                    if j == 0 {
                        return Ok(C64::new(0.0, 0.0));
                    }
                    let mut force = |freq_rad_s: f64| {
                        transmitted_forces(
                            &mut solver,
                            model,
                            Fidelity::Reduced,
                            &one,
                            freq_rad_s,
                            speed,
                        )
                        .map(|f| f[0])
                    };
                    let (fwd, bwd) = (force(w)?, force(-w)?);
                    // taper the last 10 % of the band to zero
                    let taper =
                        ((f_max - j as f64 * BROADBAND_DF_HZ) / (0.1 * f_max)).clamp(0.0, 1.0);
                    Ok(0.5 * (fwd + bwd.conj()) / case_mass_kg * taper)
                })
                .collect()
        })
        .collect()
}

/// The simulated rotor's plane unbalances, kg m: its own and with the masses on its planes,
/// and the trial mass among them (`PLANE:MASS_MG@ANGLE_DEG/RADIUS_MM`). `drawn` holds the
/// default: the design amounts at angles drawn from the session's seed. An error names the
/// field under `simulator.runup`.
struct RotorUnbalance {
    own: Vec<C64>,
    total: Vec<C64>,
    trial: Option<String>,
}

fn rotor_unbalance(
    config: &crate::config::RigConfig,
    settings: &SimRunup,
    drawn: &[(usize, f64, f64)],
) -> Result<RotorUnbalance, String> {
    let planes = drawn.len();
    let mut own: Vec<C64> = drawn
        .iter()
        .map(|&(_, u, a)| C64::from_polar(u, a))
        .collect();
    if let Some(spec) = &settings.unbalance {
        let design_grade = config
            .unbalance
            .as_ref()
            .map_or(0.0, |u| u.balance_grade_mm_s);
        let amounts: Vec<f64> = match (&spec.amount_g_mm, spec.grade_mm_s) {
            (Some(_), Some(_)) => {
                return Err("unbalance: give grade_mm_s or amount_g_mm, not both".into());
            }
            (Some(a), None) if a.len() != planes => {
                return Err(format!(
                    "unbalance.amount_g_mm: {} amounts for {planes} planes",
                    a.len()
                ));
            }
            (Some(a), None) => a.iter().map(|g| g * 1e-6).collect(),
            (None, Some(g)) if !(g.is_finite() && g >= 0.0) => {
                return Err(format!("unbalance.grade_mm_s: must be 0 or more, got {g}"));
            }
            (None, Some(g)) => drawn
                .iter()
                .map(|&(_, u, _)| u * g / design_grade.max(f64::MIN_POSITIVE))
                .collect(),
            (None, None) => drawn.iter().map(|&(_, u, _)| u).collect(),
        };
        if amounts.iter().any(|a| !(a.is_finite() && *a >= 0.0)) {
            return Err("unbalance.amount_g_mm: amounts must be 0 or more".into());
        }
        let angles: Vec<f64> = match (&spec.angle_deg, spec.angle_seed) {
            (Some(a), _) if a.len() != planes => {
                return Err(format!(
                    "unbalance.angle_deg: {} angles for {planes} planes",
                    a.len()
                ));
            }
            (Some(a), _) => a.iter().map(|d| d.to_radians()).collect(),
            (None, Some(seed)) => {
                let mut rng = Rng::fork(seed, 10);
                (0..planes).map(|_| rng.range(0.0, 2.0 * PI)).collect()
            }
            (None, None) => drawn.iter().map(|&(_, _, a)| a).collect(),
        };
        own = amounts
            .iter()
            .zip(&angles)
            .map(|(&u, &a)| C64::from_polar(u, a))
            .collect();
    }
    let mut total = own.clone();
    let mut trial = None;
    for (i, m) in settings.masses.iter().enumerate() {
        let field = |what: &str| format!("masses[{i}].{what}");
        if m.plane == 0 || m.plane > planes {
            return Err(format!("{}: plane {} of {planes}", field("plane"), m.plane));
        }
        if !(m.mass_mg.is_finite() && m.mass_mg >= 0.0) {
            return Err(format!(
                "{}: must be 0 or more, got {}",
                field("mass_mg"),
                m.mass_mg
            ));
        }
        let radius_mm = match m.radius_mm {
            Some(r) => r,
            None => config
                .balancing
                .as_ref()
                .and_then(|b| b.radius_mm.get(m.plane - 1).copied())
                .ok_or_else(|| {
                    format!(
                        "{}: not given, and the config has no balancing.radius_mm for plane {}",
                        field("radius_mm"),
                        m.plane
                    )
                })?,
        };
        if !(radius_mm.is_finite() && radius_mm > 0.0) {
            return Err(format!(
                "{}: must be positive, got {radius_mm}",
                field("radius_mm")
            ));
        }
        let mass = crate::balance::PlaneMass {
            plane: m.plane - 1,
            mass_kg: m.mass_mg * 1e-6,
            radius_m: radius_mm * 1e-3,
            angle_rad: m.angle_deg.to_radians(),
            removed: m.removed,
        };
        total[m.plane - 1] += mass.unbalance_kg_m();
        if m.trial {
            if trial.is_some() {
                return Err(format!(
                    "{}: a second trial mass; a trial run has one",
                    field("trial")
                ));
            }
            trial = Some(format!(
                "{}:{}@{}/{}",
                m.plane, m.mass_mg, m.angle_deg, radius_mm
            ));
        }
    }
    Ok(RotorUnbalance { own, total, trial })
}
