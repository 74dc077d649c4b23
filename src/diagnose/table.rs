//! Measured values from elsewhere as sessions of the diagnosis: results that exist only in a
//! report or in another tool's output (free-free natural frequencies of a hammer test, a
//! critical speed or the range it was seen in), each with its uncertainty, its source and the
//! rig it was measured on; the table's format, its checks, and what a model predicts of each
//! entry. Pure numerics once parsed: no I/O.
//!
//! The table is TOML:
//! ```toml
//! [[free_free]]
//! rig = "free-free"                 # an embedded rig config's name, or
//! # config = "my-rig.toml"          # a rig config file, relative to the table
//! source = "Table 3.6"
//! modes_hz = [2957.0, 5151.0]
//! std_hz = [15.0, 26.0]             # one standard deviation each (or one for all)
//!
//! [[critical_speed]]
//! rig = "etc-prototype"
//! source = "4.8, case accelerometer 1X"
//! order = 1                         # the first critical of the run-up
//! range_rpm = [45000.0, 50000.0]    # seen somewhere in here (uniform), or
//! # speed_rpm = 47500.0 and std_rpm = 500.0
//! ```
//! A range `[a, b]` is taken as uniform: `(a + b) / 2` with standard deviation
//! `(b - a) / sqrt(12)`. A free-free entry's modes are paired in order with the model's in
//! the rig's hammer band (`observe`), a critical speed with the model's `order`-th critical
//! of its design unbalance response at the case accelerometer (what a run-up's 1X shows).

use super::DiagnoseError;
use super::gap::{GapItem, Regime};
use crate::analysis::runup::RunupModel;
use crate::config::RigConfig;
use crate::rig::RigModel;
use serde::Deserialize;

/// The table as written.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableFile {
    #[serde(default)]
    pub free_free: Vec<FreeFreeEntry>,
    #[serde(default)]
    pub critical_speed: Vec<CriticalEntry>,
}

/// Where an entry's rig config comes from.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigRef {
    /// An embedded rig config's `rig.name`.
    pub rig: Option<String>,
    /// A rig config file, relative to the table's directory.
    pub config: Option<String>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FreeFreeEntry {
    #[serde(flatten)]
    pub rig: RigRef,
    pub source: String,
    pub modes_hz: Vec<f64>,
    pub std_hz: Vec<f64>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CriticalEntry {
    #[serde(flatten)]
    pub rig: RigRef,
    pub source: String,
    #[serde(default = "first")]
    pub order: usize,
    pub range_rpm: Option<[f64; 2]>,
    pub speed_rpm: Option<f64>,
    pub std_rpm: Option<f64>,
}

fn first() -> usize {
    1
}

/// One entry, checked: what it measured, in SI-free units as written (Hz, rpm).
#[derive(Clone, Debug, PartialEq)]
pub enum Entry {
    FreeFree {
        modes_hz: Vec<f64>,
        std_hz: Vec<f64>,
    },
    Critical {
        order: usize,
        speed_rpm: f64,
        std_rpm: f64,
    },
}

/// A problem of the table, naming the field.
#[derive(Debug, thiserror::Error)]
#[error("{field}: {message}")]
pub struct TableProblem {
    pub field: String,
    pub message: String,
}

fn problem(field: String, message: impl Into<String>) -> TableProblem {
    TableProblem {
        field,
        message: message.into(),
    }
}

fn positive(field: String, x: f64) -> Result<f64, TableProblem> {
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(problem(field, format!("must be positive, got {x}")))
    }
}

impl FreeFreeEntry {
    /// The entry checked; `field` names it in errors (`free_free[0]`).
    pub fn entry(&self, field: &str) -> Result<Entry, TableProblem> {
        if self.modes_hz.is_empty() {
            return Err(problem(format!("{field}.modes_hz"), "no mode given"));
        }
        let mut modes_hz = Vec::new();
        for (i, &f) in self.modes_hz.iter().enumerate() {
            modes_hz.push(positive(format!("{field}.modes_hz[{i}]"), f)?);
        }
        if modes_hz.windows(2).any(|w| w[1] <= w[0]) {
            return Err(problem(
                format!("{field}.modes_hz"),
                "the modes must be given in increasing order",
            ));
        }
        let std_hz = match self.std_hz.len() {
            1 => vec![self.std_hz[0]; modes_hz.len()],
            n if n == modes_hz.len() => self.std_hz.clone(),
            n => {
                return Err(problem(
                    format!("{field}.std_hz"),
                    format!(
                        "{n} values for {} modes (give one, or one each)",
                        modes_hz.len()
                    ),
                ));
            }
        };
        for (i, &s) in std_hz.iter().enumerate() {
            positive(format!("{field}.std_hz[{i}]"), s)?;
        }
        Ok(Entry::FreeFree { modes_hz, std_hz })
    }
}

impl CriticalEntry {
    pub fn entry(&self, field: &str) -> Result<Entry, TableProblem> {
        if self.order == 0 {
            return Err(problem(format!("{field}.order"), "counts from 1"));
        }
        let (speed_rpm, std_rpm) = match (self.range_rpm, self.speed_rpm, self.std_rpm) {
            (Some([a, b]), None, None) => {
                positive(format!("{field}.range_rpm[0]"), a)?;
                positive(format!("{field}.range_rpm[1]"), b)?;
                if b <= a {
                    return Err(problem(
                        format!("{field}.range_rpm"),
                        format!("[{a}, {b}] is no range"),
                    ));
                }
                (0.5 * (a + b), (b - a) / 12f64.sqrt())
            }
            (None, Some(s), Some(d)) => (
                positive(format!("{field}.speed_rpm"), s)?,
                positive(format!("{field}.std_rpm"), d)?,
            ),
            _ => {
                return Err(problem(
                    field.to_string(),
                    "give either range_rpm, or speed_rpm with std_rpm",
                ));
            }
        };
        Ok(Entry::Critical {
            order: self.order,
            speed_rpm,
            std_rpm,
        })
    }
}

impl RigRef {
    pub fn check(&self, field: &str) -> Result<(), TableProblem> {
        match (&self.rig, &self.config) {
            (Some(_), None) | (None, Some(_)) => Ok(()),
            _ => Err(problem(
                field.to_string(),
                "give either rig (an embedded rig config's name) or config (a file)",
            )),
        }
    }
}

/// The speed grid's top for a critical's prediction: twice the measured speed, within the
/// rig's maximum.
fn top_rpm(config: &RigConfig, speed_rpm: f64) -> f64 {
    let max = config.rig.max_speed_rpm.unwrap_or(f64::INFINITY);
    (2.0 * speed_rpm).min(max)
}

/// The model's free-free modes from the hammer band's bottom to `crate::compare::PAIRING_REACH` times its
/// top, for values measured without a recording (`table`).
fn free_free_modes(rig: &RigModel) -> Result<Vec<crate::compare::PredictedMode>, DiagnoseError> {
    let config = &rig.config;
    let rotor = rig.free_rotor();
    let band = config.processing.hammer.band_hz;
    let m = crate::fem::modes::FreeFreeModes::up_to(
        &rotor,
        2.0 * crate::compare::PAIRING_REACH * band[1],
        &[],
    )?;
    Ok(crate::compare::PredictedMode::of(
        &m,
        band[0],
        crate::compare::PAIRING_REACH * band[1],
    ))
}

/// What `config` predicts of `entry`: its observables (the measured values against the
/// model's).
pub fn observe(entry: &Entry, rig: &RigModel) -> Result<Vec<GapItem>, DiagnoseError> {
    let config = &rig.config;
    let d = &config.diagnosis;
    match entry {
        Entry::FreeFree { modes_hz, std_hz } => {
            let measured: Vec<crate::dsp::modal::ModeEstimate> = modes_hz
                .iter()
                .zip(std_hz)
                .map(|(&freq_hz, &freq_std_hz)| crate::dsp::modal::ModeEstimate {
                    freq_hz,
                    damping_ratio: f64::NAN,
                    freq_std_hz,
                    damping_ratio_std: f64::NAN,
                    damping_ratio_windowed: f64::NAN,
                })
                .collect();
            let predicted = free_free_modes(rig)?;
            let band = config.processing.hammer.band_hz;
            let (comparison, _) = crate::compare::paired_in_order(&measured, &predicted, band);
            Ok(comparison
                .iter()
                .filter_map(|c| {
                    let m = c.measured_hz?;
                    let std = measured.iter().find(|e| e.freq_hz == m)?.freq_std_hz;
                    Some(GapItem::new(
                        format!("free_free.mode{}.freq_hz", c.mode),
                        [m, c.predicted_hz, std],
                        "Hz",
                        Regime::Standstill,
                        d,
                    ))
                })
                .collect())
        }
        Entry::Critical {
            order,
            speed_rpm,
            std_rpm,
        } => {
            if config.supports.is_empty() {
                return Err(DiagnoseError::Unfit(format!(
                    "rig '{}' has no supports: it has no critical speed",
                    config.rig.name
                )));
            }
            let model = RunupModel::for_response(rig, top_rpm(config, *speed_rpm))?;
            let peaks = model.design_criticals();
            let criticals: Vec<f64> = peaks
                .iter()
                .filter(|p| p.critical)
                .map(|p| p.speed_rpm)
                .collect();
            let Some(&predicted) = criticals.get(order - 1) else {
                // no such critical in the model: nothing to hold the measurement against
                return Ok(Vec::new());
            };
            Ok(vec![GapItem::new(
                format!("critical.run-up.{order}.speed_rpm"),
                [*speed_rpm, predicted, *std_rpm],
                "rpm",
                Regime::Rotation,
                d,
            )])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> TableFile {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn a_range_is_taken_as_uniform_and_bad_fields_are_named() {
        let t = parse(
            "[[critical_speed]]\nrig = \"etc-prototype\"\nsource = \"x\"\nrange_rpm = [45000.0, 50000.0]\n",
        );
        let e = t.critical_speed[0].entry("critical_speed[0]").unwrap();
        let Entry::Critical {
            speed_rpm, std_rpm, ..
        } = e
        else {
            panic!("{e:?}")
        };
        assert_eq!(speed_rpm, 47_500.0);
        assert!((std_rpm - 5000.0 / 12f64.sqrt()).abs() < 1e-9);
        let t = parse(
            "[[free_free]]\nrig = \"free-free\"\nsource = \"x\"\nmodes_hz = [5151.0, 2957.0]\nstd_hz = [10.0]\n",
        );
        let err = t.free_free[0].entry("free_free[0]").unwrap_err();
        assert_eq!(err.field, "free_free[0].modes_hz");
        let t = parse(
            "[[free_free]]\nrig = \"free-free\"\nsource = \"x\"\nmodes_hz = [2957.0, 5151.0]\nstd_hz = [10.0, -1.0]\n",
        );
        let err = t.free_free[0].entry("free_free[0]").unwrap_err();
        assert_eq!(err.field, "free_free[0].std_hz[1]");
    }
}
