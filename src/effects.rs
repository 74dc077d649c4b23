//! The library of unmodelled effects: each a documented change to a rig config, with physical
//! parameters and bounds. The simulator injects them (`--effect NAME:param=value,...`) and the
//! diagnosis fits them; both go through `Effect::apply`, so they mean the same thing.
//!
//! | effect | parameters | change |
//! |---|---|---|
//! | `active_part_stiffness` | `scale` (0.3-3) | the semi-structural modulus under the active part times `scale` |
//! | `added_mass` | `mass_g` (0-50), `position_mm` | a point mass (a sensor, a spacer) |
//! | `support_temperature` | `delta_c` (-20-60) | O-rings at `delta_c` above the temperature of their identification: WLF shift |
//! | `support_stiffness` | `scale` (0.3-3) | every O-ring's complex stiffness times `scale` |
//! | `magnetic_pull` | `stiffness_n_m` (0-1e7, and below the rig's static stability limit: `magnetic_pull_limit_n_m`, 7.9e5 for the default rig) | a negative radial stiffness at the active part's centre, run-ups only (the machine is energised) |
//! | `bearing_stiffness` | `stiffness_n_m` (1e5-1e9) | the ball contact stiffness in series with the O-rings |
//! | `overhung_disk` | `mass_g` (0-100), `transverse_inertia_kg_m2`, `polar_inertia_kg_m2`, `end` (`start` or `end`) | a disk at a shaft end |
//!
//! Temperature shift law (time-temperature superposition, Williams-Landel-Ferry):
//! `log10 a_T = -C1 dT / (C2 + dT)` with `C1 = 8.86`, `C2 = 101.6 K`, the "universal" constants
//! for a reference temperature about 50 K above the glass transition (an NBR or FKM O-ring at
//! room temperature). A Maxwell branch's relaxation time `c_i / k_i` scales by `a_T`, so each
//! branch damping `c_i` is multiplied by `a_T` and the stiffnesses are kept: a warmer O-ring
//! behaves like a colder one at a lower frequency.

use crate::config::{PointMassSpec, RadialSpringSpec, RigConfig};
use crate::rig::RigModel;
use crate::session::TestKind;
use std::collections::BTreeMap;
use std::fmt;

const WLF_C1: f64 = 8.86;
const WLF_C2_K: f64 = 101.6;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EffectError {
    #[error("effect '{0}': unknown (known: {known})", known = NAMES.join(", "))]
    Unknown(String),
    #[error("effect '{effect}': {message}")]
    Parameter { effect: String, message: String },
}

/// Names of every effect in the library.
pub const NAMES: [&str; 7] = [
    "active_part_stiffness",
    "added_mass",
    "support_temperature",
    "support_stiffness",
    "magnetic_pull",
    "bearing_stiffness",
    "overhung_disk",
];

/// Which end of the shaft.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum End {
    Start,
    End,
}

/// One effect with its parameters (SI in the fields, as named).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "effect", rename_all = "snake_case")]
pub enum Effect {
    ActivePartStiffness {
        scale: f64,
    },
    AddedMass {
        mass_kg: f64,
        position_mm: f64,
    },
    SupportTemperature {
        delta_c: f64,
    },
    SupportStiffness {
        scale: f64,
    },
    MagneticPull {
        stiffness_n_m: f64,
    },
    BearingStiffness {
        stiffness_n_m: f64,
    },
    OverhungDisk {
        mass_kg: f64,
        transverse_inertia_kg_m2: f64,
        polar_inertia_kg_m2: f64,
        end: End,
    },
}

impl Effect {
    pub fn name(&self) -> &'static str {
        match self {
            Effect::ActivePartStiffness { .. } => NAMES[0],
            Effect::AddedMass { .. } => NAMES[1],
            Effect::SupportTemperature { .. } => NAMES[2],
            Effect::SupportStiffness { .. } => NAMES[3],
            Effect::MagneticPull { .. } => NAMES[4],
            Effect::BearingStiffness { .. } => NAMES[5],
            Effect::OverhungDisk { .. } => NAMES[6],
        }
    }

    /// Parses `NAME:param=value,param=value`.
    pub fn parse(text: &str) -> Result<Self, EffectError> {
        let (name, params) = text.split_once(':').unwrap_or((text, ""));
        let name = name.trim();
        let perr = |message: String| EffectError::Parameter {
            effect: name.to_string(),
            message,
        };
        let mut p = BTreeMap::new();
        for kv in params.split(',').filter(|s| !s.trim().is_empty()) {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| perr(format!("'{kv}' is not param=value")))?;
            if p.insert(k.trim().to_string(), v.trim().to_string())
                .is_some()
            {
                return Err(perr(format!("{} is given twice", k.trim())));
            }
        }
        let end_param = p.remove("end");
        let mut take = |key: &str, default: Option<f64>, lo: f64, hi: f64| {
            let value = match p.remove(key) {
                Some(v) => v
                    .parse::<f64>()
                    .map_err(|_| perr(format!("{key}: '{v}' is not a number")))?,
                None => default.ok_or_else(|| perr(format!("{key} is required")))?,
            };
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                return Err(perr(format!("{key} = {value} is outside {lo} to {hi}")));
            }
            Ok(value)
        };
        let effect = match name {
            "active_part_stiffness" => Effect::ActivePartStiffness {
                scale: take("scale", None, 0.3, 3.0)?,
            },
            "added_mass" => Effect::AddedMass {
                mass_kg: take("mass_g", None, 0.0, 50.0)? * 1e-3,
                position_mm: take("position_mm", None, -1e6, 1e6)?,
            },
            "support_temperature" => Effect::SupportTemperature {
                delta_c: take("delta_c", None, -20.0, 60.0)?,
            },
            "support_stiffness" => Effect::SupportStiffness {
                scale: take("scale", None, 0.3, 3.0)?,
            },
            "magnetic_pull" => Effect::MagneticPull {
                stiffness_n_m: take("stiffness_n_m", None, 0.0, 1e7)?,
            },
            "bearing_stiffness" => Effect::BearingStiffness {
                stiffness_n_m: take("stiffness_n_m", None, 1e5, 1e9)?,
            },
            "overhung_disk" => {
                let end = match end_param.as_deref() {
                    None | Some("end") => End::End,
                    Some("start") => End::Start,
                    Some(other) => return Err(perr(format!("end: '{other}' is not start or end"))),
                };
                Effect::OverhungDisk {
                    mass_kg: take("mass_g", None, 0.0, 100.0)? * 1e-3,
                    transverse_inertia_kg_m2: take(
                        "transverse_inertia_kg_m2",
                        Some(0.0),
                        0.0,
                        1e-3,
                    )?,
                    polar_inertia_kg_m2: take("polar_inertia_kg_m2", Some(0.0), 0.0, 1e-3)?,
                    end,
                }
            }
            other => return Err(EffectError::Unknown(other.to_string())),
        };
        if let Some(k) = p.keys().next() {
            return Err(perr(format!("unknown parameter '{k}'")));
        }
        if end_param.is_some() && !matches!(effect, Effect::OverhungDisk { .. }) {
            return Err(perr("unknown parameter 'end'".into()));
        }
        Ok(effect)
    }

    /// WLF shift factor of the O-rings' relaxation times at `delta_c` above the reference.
    pub fn wlf_shift(delta_c: f64) -> f64 {
        10f64.powf(-WLF_C1 * delta_c / (WLF_C2_K + delta_c))
    }

    /// The temperature shift, K, whose WLF shift factor is `10^log10_shift` (the inverse of
    /// `wlf_shift`; `None` beyond the law's asymptote, `log10_shift <= -C1`).
    pub fn wlf_delta_c(log10_shift: f64) -> Option<f64> {
        (log10_shift > -WLF_C1).then(|| -log10_shift * WLF_C2_K / (WLF_C1 + log10_shift))
    }

    /// Changes `config` as the effect says, for a session of kind `test`. An effect with no
    /// meaning for the config (a support effect on a free rotor, the magnetic pull at
    /// standstill) leaves it unchanged and says so in the returned flag.
    pub fn apply(&self, config: &mut RigConfig, test: TestKind) -> Result<bool, EffectError> {
        let perr = |message: &str| EffectError::Parameter {
            effect: self.name().to_string(),
            message: message.to_string(),
        };
        let length = config.shaft_length_mm();
        match *self {
            Effect::ActivePartStiffness { scale } => {
                let a = config
                    .active_part
                    .as_mut()
                    .ok_or_else(|| perr("the rig has no active part"))?;
                let e = a
                    .semi_structural_youngs_modulus_pa
                    .as_mut()
                    .ok_or_else(|| perr("needs the semi_structural active-part model"))?;
                *e *= scale;
            }
            Effect::AddedMass {
                mass_kg,
                position_mm,
            } => {
                if !(0.0..=length).contains(&position_mm) {
                    return Err(perr("position_mm is outside the shaft"));
                }
                config.point_masses.push(PointMassSpec {
                    name: "effect_added_mass".into(),
                    position_mm,
                    mass_kg: mass_kg.max(1e-9),
                    transverse_inertia_kg_m2: 0.0,
                    polar_inertia_kg_m2: 0.0,
                });
            }
            Effect::SupportTemperature { delta_c } => {
                let a_t = Self::wlf_shift(delta_c);
                for s in &mut config.supports {
                    for b in &mut s.maxwell_wiechert.branches {
                        b.damping_ns_m *= a_t;
                    }
                }
                return Ok(!config.supports.is_empty());
            }
            Effect::SupportStiffness { scale } => {
                for s in &mut config.supports {
                    let mw = &mut s.maxwell_wiechert;
                    mw.k0_n_m *= scale;
                    for b in &mut mw.branches {
                        b.stiffness_n_m *= scale;
                        b.damping_ns_m *= scale;
                    }
                }
                return Ok(!config.supports.is_empty());
            }
            Effect::MagneticPull { stiffness_n_m } => {
                if test != TestKind::Runup || config.supports.is_empty() {
                    return Ok(false);
                }
                let a = config
                    .active_part
                    .as_ref()
                    .ok_or_else(|| perr("the rig has no active part"))?;
                config.radial_springs.push(RadialSpringSpec {
                    name: "effect_magnetic_pull".into(),
                    position_mm: a.start_mm + 0.5 * a.length_mm,
                    stiffness_n_m: -stiffness_n_m,
                });
            }
            Effect::BearingStiffness { stiffness_n_m } => {
                for s in &mut config.supports {
                    s.ball_stiffness_n_m = stiffness_n_m;
                }
                return Ok(!config.supports.is_empty());
            }
            Effect::OverhungDisk {
                mass_kg,
                transverse_inertia_kg_m2,
                polar_inertia_kg_m2,
                end,
            } => config.point_masses.push(PointMassSpec {
                name: "effect_overhung_disk".into(),
                position_mm: match end {
                    End::Start => 0.0,
                    End::End => length,
                },
                mass_kg: mass_kg.max(1e-9),
                transverse_inertia_kg_m2,
                polar_inertia_kg_m2,
            }),
        }
        Ok(true)
    }
}

/// The magnetic pull at which the rig on its supports loses its static stiffness at the
/// active part's centre, N/m: `1 / c`, `c` the static compliance there with every O-ring
/// relaxed to its `k0` (in series with the balls) and the effects already in `config`. A pull
/// past it pulls the rotor over onto its stops. `None` for a rig without supports (the pull
/// does not apply); negative when the effects in `config` have already passed it (by
/// as much).
pub fn magnetic_pull_limit_n_m(config: &RigConfig) -> Result<Option<f64>, EffectError> {
    let merr = |message: String| EffectError::Parameter {
        effect: NAMES[4].to_string(),
        message,
    };
    let mut c = config.clone();
    // a pull of nothing puts a node at its point
    let probe = Effect::MagneticPull { stiffness_n_m: 0.0 };
    if !probe.apply(&mut c, TestKind::Runup)? {
        return Ok(None);
    }
    let at_mm = c.radial_springs.last().map_or(0.0, |s| s.position_mm);
    let model = RigModel::build(&c).map_err(|e| merr(format!("the rig's model: {e}")))?;
    let (Some(supported), Some(node)) = (model.supported.as_ref(), model.node_at_mm(at_mm)) else {
        return Ok(None);
    };
    let compliance_m_n = supported
        .static_compliance_m_n(2 * node)
        .map_err(|e| merr(format!("the rig's static stiffness: {e}")))?;
    Ok(Some(1.0 / compliance_m_n))
}

impl fmt::Display for Effect {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let j = serde_json::to_value(self).map_err(|_| fmt::Error)?;
        write!(f, "{}", j)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wlf_delta_c_inverts_the_shift_law() {
        // 10 K above the reference: log10 a_T = -8.86 * 10 / 111.6 = -0.7939
        assert!((Effect::wlf_shift(10.0).log10() + 0.793_907).abs() < 1e-6);
        for dt in [-15.0, -3.0, 0.0, 8.05, 45.0] {
            let back = Effect::wlf_delta_c(Effect::wlf_shift(dt).log10()).unwrap();
            assert!((back - dt).abs() < 1e-9, "{dt} {back}");
        }
        assert_eq!(Effect::wlf_delta_c(-WLF_C1), None);
    }

    #[test]
    fn parse_names_the_bad_parameter() {
        assert_eq!(
            Effect::parse("support_stiffness:scale=1.2"),
            Ok(Effect::SupportStiffness { scale: 1.2 })
        );
        let e = Effect::parse("support_stiffness:scale=9").unwrap_err();
        assert!(e.to_string().contains("scale = 9 is outside"), "{e}");
        let e = Effect::parse("added_mass:mass_g=2").unwrap_err();
        assert!(e.to_string().contains("position_mm is required"), "{e}");
        let e = Effect::parse("warp_drive:x=1").unwrap_err();
        assert!(e.to_string().contains("unknown"), "{e}");
        let e = Effect::parse("magnetic_pull:stiffness_n_m=1e4,colour=red").unwrap_err();
        assert!(e.to_string().contains("unknown parameter 'colour'"), "{e}");
        // a parameter given twice is a mistake, not the last one winning
        let e = Effect::parse("added_mass:mass_g=5,mass_g=6,position_mm=20").unwrap_err();
        assert!(e.to_string().contains("mass_g is given twice"), "{e}");
    }

    #[test]
    fn pull_limit_of_a_stiff_shaft_is_that_of_a_rigid_body_on_two_springs() {
        let mut config = RigConfig::parse(
            crate::config::DEFAULT_CONFIG,
            std::path::Path::new("default"),
        )
        .unwrap();
        for m in config.materials.values_mut() {
            m.youngs_modulus_pa *= 1e4;
        }
        if let Some(e) = config
            .active_part
            .as_mut()
            .and_then(|a| a.semi_structural_youngs_modulus_pa.as_mut())
        {
            *e *= 1e4;
        }
        // each support: its O-rings' k0 in parallel, in series with the balls
        let k: Vec<(f64, f64)> = config
            .supports
            .iter()
            .map(|s| {
                let mount = s.maxwell_wiechert.k0_n_m * f64::from(s.orings);
                (
                    s.position_mm * 1e-3,
                    1.0 / (1.0 / mount + 1.0 / s.ball_stiffness_n_m),
                )
            })
            .collect();
        let a = config.active_part.as_ref().unwrap();
        let z = (a.start_mm + 0.5 * a.length_mm) * 1e-3;
        // a rigid body: translation of the stiffness centre plus rotation about it
        let k_sum: f64 = k.iter().map(|&(_, k)| k).sum();
        let centre = k.iter().map(|&(zi, k)| k * zi).sum::<f64>() / k_sum;
        let k_tilt: f64 = k.iter().map(|&(zi, k)| k * (zi - centre).powi(2)).sum();
        let expected = 1.0 / (1.0 / k_sum + (z - centre).powi(2) / k_tilt);
        let limit = magnetic_pull_limit_n_m(&config).unwrap().unwrap();
        assert!((limit / expected - 1.0).abs() < 1e-3, "{limit} {expected}");
        // the pull at 80 % of it leaves a fifth
        let mut pulled = config.clone();
        Effect::MagneticPull {
            stiffness_n_m: 0.8 * limit,
        }
        .apply(&mut pulled, TestKind::Runup)
        .unwrap();
        let margin = magnetic_pull_limit_n_m(&pulled).unwrap().unwrap();
        assert!((margin / limit - 0.2).abs() < 1e-6, "{margin} {limit}");
        // the real shaft bends a little: its limit is lower
        let flexible = RigConfig::parse(
            crate::config::DEFAULT_CONFIG,
            std::path::Path::new("default"),
        )
        .unwrap();
        let real = magnetic_pull_limit_n_m(&flexible).unwrap().unwrap();
        assert!(real < limit && real > 0.9 * limit, "{real} {limit}");
    }

    #[test]
    fn wlf_shift_slows_nothing_at_the_reference_and_speeds_up_when_warm() {
        assert_eq!(Effect::wlf_shift(0.0), 1.0);
        // 10 K warmer: log10 a_T = -88.6 / 111.6 = -0.794
        assert!((Effect::wlf_shift(10.0).log10() + 0.793_907).abs() < 1e-5);
    }
}
