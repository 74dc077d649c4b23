//! Hammer-test analysis: the hit processor set up from the rig config and the session's points,
//! fed block by block, and its results held against the embedded model's prediction at the same
//! excitation and response points (the accelerometer's mass is in the config's rotor).

use super::{AnalysisError, ResultMessage};
pub use crate::compare::PredictedMode;
use crate::compare::{HammerVerdict, ModeComparison, compare_modes, frac, verdict};
use crate::config::RigConfig;
use crate::dsp::hammer::{FRF_FORM, HammerProcessor, HitReport};
use crate::dsp::modal::ModeEstimate;
use crate::fem::modes::FreeFreeModes;
use crate::proto::SampleBlock;
use crate::rig::RigModel;
use crate::signal::ChannelRole;

/// The averaged FRF as the JSON report gives it: bins from 0 Hz to the top of the band.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FrfReport {
    pub form: &'static str,
    pub hits_averaged: usize,
    pub freq_hz: Vec<f64>,
    pub h1_re: Vec<f64>,
    pub h1_im: Vec<f64>,
    pub h2_re: Vec<f64>,
    pub h2_im: Vec<f64>,
    pub hv_re: Vec<f64>,
    pub hv_im: Vec<f64>,
    pub coherence: Vec<f64>,
    /// The model's accelerance at the same points and bins.
    pub predicted_re: Vec<f64>,
    pub predicted_im: Vec<f64>,
}

/// Everything a hammer session gives.
#[derive(Clone, Debug, serde::Serialize)]
pub struct HammerResults {
    pub hits: Vec<HitReport>,
    pub frf: Option<FrfReport>,
    pub modes: Vec<ModeEstimate>,
    /// Why `modes` is empty though hits were recorded (too few accepted hits), if so.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modes_limit: Option<String>,
    pub comparison: Vec<ModeComparison>,
    pub verdict: Option<HammerVerdict>,
    /// The limits in force: natural-frequency tolerance, %, and the least coherence.
    pub tolerance_pct: f64,
    pub min_coherence: f64,
}

/// The model's modes are kept to this many times the band's top, the rest stand in by
/// their static flexibility (`FreeFreeModes::up_to`: the FRF in the band within 1e-4 of the
/// complete modal sum).
const MODES_UP_TO_BAND_TOPS: f64 = 4.0;

/// The accelerometer a hammer session's FRF is of: `processing.hammer.response_channel`, or
/// the rig's only response channel.
fn response_channel(config: &RigConfig) -> Result<&crate::config::ChannelSpec, AnalysisError> {
    let responses: Vec<&crate::config::ChannelSpec> = config
        .channels
        .iter()
        .filter(|c| c.role == ChannelRole::Response)
        .collect();
    match (&config.processing.hammer.response_channel, responses.as_slice()) {
        (Some(name), _) => responses
            .iter()
            .find(|c| &c.name == name)
            .copied()
            .ok_or_else(|| {
                AnalysisError::Config(format!(
                    "processing.hammer.response_channel = '{name}' is no channel with role = \"response\" (those are: {})",
                    responses.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ")
                ))
            }),
        (None, []) => Err(AnalysisError::Config(
            "the rig config has no channel with role = \"response\"".into(),
        )),
        (None, [one]) => Ok(one),
        (None, many) => Err(AnalysisError::Config(format!(
            "the rig config has {} response channels ({}): a hammer session gives the FRF of one; name it with processing.hammer.response_channel",
            many.len(),
            many.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ")
        ))),
    }
}

/// The embedded model as a hammer session at given points sees it: the free-free modes
/// (to `MODES_UP_TO_BAND_TOPS` times the band's top, the rest by their static flexibility),
/// the excitation and response DOFs, the band and the limits. Holding a measurement against it
/// is a pure function (`hold`).
/// The hit processor of `config`'s force and response channels.
fn processor(config: &RigConfig) -> Result<HammerProcessor, AnalysisError> {
    let force = config.channel(ChannelRole::Force).ok_or_else(|| {
        AnalysisError::Config("the rig config has no channel with role = \"force\"".into())
    })?;
    let response = response_channel(config)?;
    Ok(HammerProcessor::new(
        &config.processing.hammer,
        config.daq.sample_rate_hz,
        &force.name,
        &response.name,
        force.range,
        response.range,
    ))
}

#[derive(Clone, Debug)]
pub struct HammerModel {
    modes: FreeFreeModes,
    exc_dof: usize,
    resp_dof: usize,
    band_hz: [f64; 2],
    tolerance_pct: f64,
    min_coherence: f64,
    tau_s: f64,
}

/// A hammer session's streaming analysis: the hit processor and the model it is held against.
pub struct HammerAnalysis {
    processor: HammerProcessor,
    model: HammerModel,
}

impl HammerAnalysis {
    /// Sets up from the rig's model (and its config) and the session's excitation and
    /// response points (mm).
    pub fn new(
        rig: &RigModel,
        excitation_mm: f64,
        response_mm: f64,
    ) -> Result<Self, AnalysisError> {
        Ok(Self {
            processor: processor(&rig.config)?,
            model: HammerModel::new(rig, excitation_mm, response_mm)?,
        })
    }

    /// The same session at `config`'s sample rate (the recording's): a new processor, the
    /// model kept (it does not depend on the rate).
    pub fn resample(&mut self, config: &RigConfig) -> Result<(), AnalysisError> {
        self.processor = processor(config)?;
        Ok(())
    }

    /// The model the session is held against.
    pub fn model(&self) -> &HammerModel {
        &self.model
    }

    pub fn results(&self) -> HammerResults {
        self.model.results(&self.processor)
    }

    /// The response channel the FRF is of.
    pub fn response_channel(&self) -> &str {
        self.processor.response_channel()
    }

    /// Feeds a block; the verdicts on hits it finished.
    pub fn push(&mut self, block: &SampleBlock) -> Vec<HitReport> {
        let mut out = Vec::new();
        self.processor.push(block, &mut out);
        out
    }
}

impl HammerModel {
    /// The rig's model at the excitation and response points (mm).
    pub fn new(
        rig: &RigModel,
        excitation_mm: f64,
        response_mm: f64,
    ) -> Result<Self, AnalysisError> {
        let config = &rig.config;
        let rotor = rig.free_rotor();
        let node = |mm: f64| rotor.node_at(mm * 1e-3).ok_or(AnalysisError::NoNode(mm));
        let (exc_dof, resp_dof) = (2 * node(excitation_mm)?, 2 * node(response_mm)?);
        let p = &config.processing.hammer;
        let modes = FreeFreeModes::up_to(
            &rotor,
            MODES_UP_TO_BAND_TOPS * p.band_hz[1],
            &[exc_dof, resp_dof],
        )?;
        Ok(Self {
            modes,
            exc_dof,
            resp_dof,
            band_hz: p.band_hz,
            tolerance_pct: p.tolerance_pct,
            min_coherence: p.min_coherence,
            tau_s: p.exponential_tau_s,
        })
    }

    /// Predicted free-free natural frequencies in the band.
    pub fn predicted_hz(&self) -> Vec<f64> {
        self.modes
            .elastic_freqs_hz()
            .iter()
            .copied()
            .filter(|&f| f >= self.band_hz[0] && f <= self.band_hz[1])
            .collect()
    }

    /// Predicted free-free modes from the band's bottom to `max_hz` (which may lie above the
    /// band, up to the modes the model keeps): natural frequency and damping ratio (half the
    /// modal loss factor: hysteretic damping of the materials, an assumed value).
    pub fn predicted_modes_to(&self, max_hz: f64) -> Vec<PredictedMode> {
        PredictedMode::of(&self.modes, self.band_hz[0], max_hz)
    }

    /// The model's accelerance as an exponentially windowed measurement sees it: every pole
    /// moved left by `1/tau`, rigid modes unchanged. Each elastic mode is viscous with the
    /// damping ratio `damping(r)` gives model mode `r` (`None`: the model's `eta/2`).
    pub fn windowed_accelerance(
        &self,
        freqs_hz: &[f64],
        damping: &dyn Fn(usize) -> Option<f64>,
    ) -> Vec<crate::fem::eigen::C64> {
        use crate::fem::eigen::C64;
        let a = 1.0 / self.tau_s;
        let m = &self.modes;
        let residual = m.residual(self.resp_dof, self.exc_dof);
        let zetas: Vec<f64> = (0..m.freqs_hz.len())
            .map(|r| damping(r).unwrap_or(0.5 * m.modal_loss_factors[r]))
            .collect();
        freqs_hz
            .iter()
            .map(|&f| {
                let s = C64::new(a, 2.0 * std::f64::consts::PI * f);
                s * s * residual
                    + (0..m.freqs_hz.len())
                        .map(|r| {
                            let pp = m.shapes[(self.resp_dof, r)] * m.shapes[(self.exc_dof, r)];
                            if r < m.rigid_count {
                                return C64::new(pp, 0.0);
                            }
                            let wr = 2.0 * std::f64::consts::PI * m.freqs_hz[r];
                            C64::new(pp, 0.0)
                                * (1.0 - wr * wr / (s * s + 2.0 * zetas[r] * wr * s + wr * wr))
                        })
                        .sum::<C64>()
            })
            .collect()
    }

    /// `measured` held against this analysis' model: the comparison recomputed, and the FRF's
    /// prediction seen through the same exponential window as the measurement (like with like;
    /// `results` reports the model's own accelerance), each model mode damped as `damping`
    /// says (`windowed_accelerance`), the measurement untouched. The diagnosis asks it of
    /// the nominal model and of models with a candidate effect added.
    pub fn hold(
        &self,
        measured: &HammerResults,
        damping: &dyn Fn(usize) -> Option<f64>,
    ) -> HammerResults {
        let mut r = measured.clone();
        r.comparison = compare_modes(&r.modes, &self.predicted_hz());
        if let Some(f) = r.frf.as_mut() {
            let predicted = self.windowed_accelerance(&f.freq_hz, damping);
            f.predicted_re = predicted.iter().map(|v| v.re).collect();
            f.predicted_im = predicted.iter().map(|v| v.im).collect();
        }
        r.verdict = None;
        r
    }

    /// A processor's results held against the model.
    fn results(&self, processor: &HammerProcessor) -> HammerResults {
        let modes = processor.modes();
        let comparison = compare_modes(&modes, &self.predicted_hz());
        let frf = processor.frf().map(|e| {
            let top = e.freq_hz.partition_point(|&f| f <= self.band_hz[1]);
            let predicted = self
                .modes
                .accelerance(self.resp_dof, self.exc_dof, &e.freq_hz[..top]);
            let lo = e.freq_hz.partition_point(|&f| f < self.band_hz[0]);
            // like with like: the prediction seen through the same exponential window
            let seen = self.windowed_accelerance(&e.freq_hz[lo..top], &|_| None);
            let correlation = frac(&e.h1[lo..top], &seen);
            (
                FrfReport {
                    form: FRF_FORM,
                    hits_averaged: e.hits_averaged,
                    freq_hz: e.freq_hz[..top].to_vec(),
                    h1_re: e.h1[..top].iter().map(|v| v.re).collect(),
                    h1_im: e.h1[..top].iter().map(|v| v.im).collect(),
                    h2_re: e.h2[..top].iter().map(|v| v.re).collect(),
                    h2_im: e.h2[..top].iter().map(|v| v.im).collect(),
                    hv_re: e.hv[..top].iter().map(|v| v.re).collect(),
                    hv_im: e.hv[..top].iter().map(|v| v.im).collect(),
                    coherence: e.coherence[..top].to_vec(),
                    predicted_re: predicted.iter().map(|v| v.re).collect(),
                    predicted_im: predicted.iter().map(|v| v.im).collect(),
                },
                correlation,
            )
        });
        let verdict = frf
            .as_ref()
            .map(|(_, c)| verdict(&comparison, *c, self.tolerance_pct));
        HammerResults {
            hits: processor.hits().to_vec(),
            frf: frf.map(|(f, _)| f),
            modes,
            modes_limit: processor.modes_limit(),
            comparison,
            verdict,
            tolerance_pct: self.tolerance_pct,
            min_coherence: self.min_coherence,
        }
    }
}

impl HammerResults {
    /// The results as the messages of the `/spinrig/...` topics, stamped `t_ns`: the verdicts
    /// on `new_hits`, then, if any was accepted, the FRF, the modes and the comparison.
    pub fn messages(
        &self,
        new_hits: &[HitReport],
        t_ns: u64,
    ) -> Vec<(&'static str, ResultMessage)> {
        use crate::proto as pb;
        let mut out: Vec<(&'static str, ResultMessage)> = new_hits
            .iter()
            .map(|h| {
                (
                    "/spinrig/hits",
                    ResultMessage::Hit(pb::HitVerdict {
                        t_ns,
                        index: h.index as u32,
                        time_s: h.time_s,
                        peak_force_n: h.peak_force_n,
                        accepted: h.accepted,
                        reason: h.reason.clone().unwrap_or_default(),
                        coherence_with: h.coherence_with.unwrap_or(0.0),
                    }),
                )
            })
            .collect();
        if !new_hits.iter().any(|h| h.accepted) {
            return out;
        }
        if let Some(f) = &self.frf {
            let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
            out.push((
                "/spinrig/frf",
                ResultMessage::Frf(Box::new(pb::Frf {
                    t_ns,
                    form: f.form.to_string(),
                    hits_averaged: f.hits_averaged as u32,
                    freq_hz: f.freq_hz.clone(),
                    h1_re: f32s(&f.h1_re),
                    h1_im: f32s(&f.h1_im),
                    h2_re: f32s(&f.h2_re),
                    h2_im: f32s(&f.h2_im),
                    hv_re: f32s(&f.hv_re),
                    hv_im: f32s(&f.hv_im),
                    coherence: f32s(&f.coherence),
                    predicted_re: f32s(&f.predicted_re),
                    predicted_im: f32s(&f.predicted_im),
                    h1_magnitude: f
                        .h1_re
                        .iter()
                        .zip(&f.h1_im)
                        .map(|(r, i)| r.hypot(*i) as f32)
                        .collect(),
                    predicted_magnitude: f
                        .predicted_re
                        .iter()
                        .zip(&f.predicted_im)
                        .map(|(r, i)| r.hypot(*i) as f32)
                        .collect(),
                })),
            ));
        }
        out.push((
            "/spinrig/modes",
            ResultMessage::Modes(pb::Modes {
                t_ns,
                modes: self
                    .modes
                    .iter()
                    .map(|m| pb::Mode {
                        freq_hz: m.freq_hz,
                        damping_ratio: m.damping_ratio,
                        freq_std_hz: m.freq_std_hz,
                        damping_ratio_std: m.damping_ratio_std,
                    })
                    .collect(),
            }),
        ));
        if let Some(v) = &self.verdict {
            out.push((
                "/spinrig/comparison",
                ResultMessage::Comparison(pb::Comparison {
                    t_ns,
                    modes: self
                        .comparison
                        .iter()
                        .map(|c| pb::ModeComparison {
                            mode: c.mode as u32,
                            found: c.measured_hz.is_some(),
                            measured_hz: c.measured_hz.unwrap_or(0.0),
                            predicted_hz: c.predicted_hz,
                            error_pct: c.error_pct.unwrap_or(0.0),
                        })
                        .collect(),
                    frac: v.frac,
                    tolerance_pct: v.tolerance_pct,
                    passed: v.passed,
                    reason: v.reason.clone(),
                }),
            ));
        }
        out
    }
}
