//! The rig config (TOML): rotor geometry, materials, supports, measurement points, speeds and
//! analysis settings; parsing and validation with errors that name the file and the field.
//!
//! Lengths are in millimetres in the file (`*_mm`), everything else in SI units named in the
//! key (`*_pa`, `*_kg`, `*_kg_m2`, `*_n_m`, `*_ns_m`, `*_rpm`, `*_hz`). Unknown keys are errors,
//! so a misspelt key is reported rather than silently ignored. Positions are measured along the
//! shaft from the start of its first segment.
//!
//! Here: the rotor's sections and parsing; `acquisition` the channels, DAQ, CAN, test and
//! simulator sections; `operation` the processing, acceptance, diagnosis and daemon sections;
//! `validate` the checks of the model's sections, `check_sessions` those of the other two.

mod acquisition;
mod check_sessions;
mod operation;
mod validate;

pub(crate) use validate::LIMITS;
pub(crate) use validate::Validator;

pub use acquisition::{
    CanLayout, CanSection, ChannelSpec, DaqSection, ProfileStep, SampleFormat, SimHammer, SimMass,
    SimRunup, SimUnbalance, SimulatorSection, TestSpec,
};
pub use operation::{
    AcceptanceSection, DaemonSection, DaemonSource, DiagnosisSection, HammerProcessing,
    LiveSection, ProcessingSection, RunupProcessing,
};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// Positions and diameters closer than this (mm) are taken as equal.
const TOLERANCE_MM: f64 = 1e-6;
/// The model is dense: more elements than this would take minutes and gigabytes.
const MAX_ELEMENTS: f64 = 600.0;
/// Speed sweeps longer than this are refused (each Campbell speed is an eigen-solve).
const MAX_CAMPBELL_SPEEDS: usize = 2000;
const MAX_UNBALANCE_SPEEDS: usize = 100_000;

/// A problem with one field of a config.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Path of the field, e.g. `shaft.segments[2].inner_diameter_mm`.
    pub field: String,
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read the rig config: {source}")]
    Read {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{file}: {message}")]
    Parse { file: PathBuf, message: String },
    #[error("{file}: invalid rig config:\n{}", list(problems))]
    Invalid {
        file: PathBuf,
        problems: Vec<Problem>,
    },
}

fn list(problems: &[Problem]) -> String {
    problems
        .iter()
        .map(|p| format!("  {p}"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RigSection {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Maximum operating speed; required for a supported rotor.
    pub max_speed_rpm: Option<f64>,
    /// Mass of the machine case that carries the case accelerometer (run-ups).
    pub case_mass_kg: Option<f64>,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MeshSection {
    #[serde(default = "default_element_length_mm")]
    pub max_element_length_mm: f64,
}

fn default_element_length_mm() -> f64 {
    1.0
}

impl Default for MeshSection {
    fn default() -> Self {
        Self {
            max_element_length_mm: default_element_length_mm(),
        }
    }
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    pub youngs_modulus_pa: f64,
    pub density_kg_m3: f64,
    pub poisson_ratio: f64,
    #[serde(default)]
    pub loss_factor: f64,
    /// Ultimate tensile strength, needed for the burst speed of an active part of this material.
    pub tensile_strength_pa: Option<f64>,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SegmentSpec {
    pub length_mm: f64,
    pub outer_diameter_mm: f64,
    #[serde(default)]
    pub inner_diameter_mm: f64,
    pub material: String,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ShaftSection {
    /// Contiguous segments from the shaft's start.
    pub segments: Vec<SegmentSpec>,
}

/// How the laminated active part contributes to the rotor (seed, 3.3).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ActivePartModel {
    /// Mass and inertia only.
    NonStructural,
    /// Mass and inertia, with the shaft under it stiffened to `semi_structural_youngs_modulus_pa`.
    SemiStructural,
    /// Full stiffness of the part's own material, bonded to the shaft.
    Structural,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActivePartSpec {
    pub model: ActivePartModel,
    pub start_mm: f64,
    pub length_mm: f64,
    pub inner_diameter_mm: f64,
    pub outer_diameter_mm: f64,
    pub material: String,
    /// Young's modulus of the shaft under the part, for the semi-structural model.
    pub semi_structural_youngs_modulus_pa: Option<f64>,
    /// Safety factor on the tensile strength for the burst speed.
    #[serde(default = "default_safety_factor")]
    pub burst_safety_factor: f64,
}

fn default_safety_factor() -> f64 {
    1.4
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PointMassSpec {
    pub name: String,
    pub position_mm: f64,
    pub mass_kg: f64,
    #[serde(default)]
    pub transverse_inertia_kg_m2: f64,
    #[serde(default)]
    pub polar_inertia_kg_m2: f64,
}

/// A non-structural annulus carried by the shaft (a spacer mounted with play).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SleeveSpec {
    pub name: String,
    pub start_mm: f64,
    pub length_mm: f64,
    pub inner_diameter_mm: f64,
    pub outer_diameter_mm: f64,
    pub material: String,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BranchSpec {
    pub stiffness_n_m: f64,
    pub damping_ns_m: f64,
}

/// Maxwell-Wiechert parameters of one O-ring (eq 4.13).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaxwellWiechertSpec {
    pub k0_n_m: f64,
    pub branches: Vec<BranchSpec>,
}

/// Geometry and compound of one O-ring, for the data-driven model (eqs 4.4-4.11).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ORingSpec {
    pub inner_diameter_mm: f64,
    pub cross_section_mm: f64,
    pub case_bore_mm: f64,
    pub bearing_outer_diameter_mm: f64,
    pub shore_a: f64,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SupportSpec {
    pub name: String,
    pub position_mm: f64,
    /// O-rings of this support, acting in parallel.
    pub orings: u32,
    pub bearing_mass_kg: f64,
    pub ball_stiffness_n_m: f64,
    #[serde(default)]
    pub viscous_damping_ns_m: f64,
    /// Per O-ring.
    pub maxwell_wiechert: MaxwellWiechertSpec,
    pub oring: Option<ORingSpec>,
}

/// A radial spring from the shaft to ground, e.g. the unbalanced magnetic pull of the
/// energised machine (negative stiffness).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RadialSpringSpec {
    pub name: String,
    pub position_mm: f64,
    pub stiffness_n_m: f64,
}

/// Residual unbalance for the unbalance response (ISO 21940-11: `e = G / Omega_max`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct UnbalanceSpec {
    pub balance_grade_mm_s: f64,
    /// Correction planes; the permissible unbalance is shared equally between them.
    pub planes_mm: Vec<f64>,
}

/// How the rotor is balanced (`spinrig balance`): on the planes of `[unbalance]`, mass
/// removed or added at a radius, to a target grade.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BalancingSpec {
    /// Whether mass is removed from the planes (drilled, ground) or added to them.
    #[serde(default)]
    pub correction: CorrectionKind,
    /// The correction radius of each plane, mm, in the order of `unbalance.planes_mm`.
    pub radius_mm: Vec<f64>,
    /// The balance grade to reach, mm/s (ISO 21940-11).
    #[serde(default = "default_target_grade")]
    pub target_grade_mm_s: f64,
    /// The run-up speeds the influence coefficients are measured over, rpm (default: 2000 rpm
    /// to `rig.max_speed_rpm`; only what every run reaches is used).
    pub band_rpm: Option<[f64; 2]>,
    /// Spacing of those speeds, rpm.
    #[serde(default = "default_balancing_step")]
    pub step_rpm: f64,
}

impl Default for BalancingSpec {
    fn default() -> Self {
        Self {
            correction: CorrectionKind::default(),
            radius_mm: Vec::new(),
            target_grade_mm_s: default_target_grade(),
            band_rpm: None,
            step_rpm: default_balancing_step(),
        }
    }
}

/// Lowest speed of the default balancing band, rpm: below it a run-up's 1X is mostly noise.
pub const DEFAULT_BALANCING_FROM_RPM: f64 = 2000.0;

fn default_target_grade() -> f64 {
    2.5
}
fn default_balancing_step() -> f64 {
    250.0
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum CorrectionKind {
    #[default]
    Remove,
    Add,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MeasurementPointSpec {
    pub name: String,
    pub position_mm: f64,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AnalysisSpec {
    /// Top of the Campbell sweep; default 5/3 of the maximum operating speed.
    pub campbell_max_speed_rpm: Option<f64>,
    #[serde(default = "default_campbell_speeds")]
    pub campbell_speeds: usize,
    /// Branches that stay above this frequency over the whole sweep are not reported.
    #[serde(default = "default_max_freq_hz")]
    pub campbell_max_freq_hz: f64,
    #[serde(default = "default_unbalance_speeds")]
    pub unbalance_speeds: usize,
    /// Free-free modes reported up to this frequency (the accelerometer's range).
    #[serde(default = "default_max_freq_hz")]
    pub free_free_max_freq_hz: f64,
    /// Standstill modes kept in the reduced-order model.
    #[serde(default = "default_reduction_hz")]
    pub reduction_max_mode_freq_hz: f64,
}

fn default_campbell_speeds() -> usize {
    101
}
fn default_unbalance_speeds() -> usize {
    500
}
fn default_max_freq_hz() -> f64 {
    10_000.0
}
fn default_reduction_hz() -> f64 {
    50_000.0
}

impl Default for AnalysisSpec {
    fn default() -> Self {
        Self {
            campbell_max_speed_rpm: None,
            campbell_speeds: default_campbell_speeds(),
            campbell_max_freq_hz: default_max_freq_hz(),
            unbalance_speeds: default_unbalance_speeds(),
            free_free_max_freq_hz: default_max_freq_hz(),
            reduction_max_mode_freq_hz: default_reduction_hz(),
        }
    }
}

/// A rig config as written, after validation.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RigConfig {
    pub rig: RigSection,
    #[serde(default)]
    pub mesh: MeshSection,
    pub materials: BTreeMap<String, MaterialSpec>,
    pub shaft: ShaftSection,
    pub active_part: Option<ActivePartSpec>,
    #[serde(default)]
    pub point_masses: Vec<PointMassSpec>,
    #[serde(default)]
    pub sleeves: Vec<SleeveSpec>,
    #[serde(default)]
    pub supports: Vec<SupportSpec>,
    #[serde(default)]
    pub radial_springs: Vec<RadialSpringSpec>,
    pub unbalance: Option<UnbalanceSpec>,
    pub balancing: Option<BalancingSpec>,
    #[serde(default)]
    pub measurement_points: Vec<MeasurementPointSpec>,
    #[serde(default)]
    pub analysis: AnalysisSpec,
    #[serde(default)]
    pub daq: DaqSection,
    #[serde(default)]
    pub channels: Vec<ChannelSpec>,
    pub can: Option<CanSection>,
    pub test: Option<TestSpec>,
    pub simulator: Option<SimulatorSection>,
    #[serde(default)]
    pub processing: ProcessingSection,
    #[serde(default)]
    pub acceptance: AcceptanceSection,
    #[serde(default)]
    pub diagnosis: DiagnosisSection,
    #[serde(default)]
    pub daemon: DaemonSection,
}

impl RigConfig {
    /// Reads, parses and validates a rig config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates config text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        let config: RigConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            file: origin.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let problems = config.problems();
        if problems.is_empty() {
            Ok(config)
        } else {
            Err(ConfigError::Invalid {
                file: origin.to_path_buf(),
                problems,
            })
        }
    }

    /// Length of the shaft, mm.
    pub fn shaft_length_mm(&self) -> f64 {
        self.shaft.segments.iter().map(|s| s.length_mm).sum()
    }

    /// Shaft segments with their start and end positions, mm.
    pub fn segment_spans_mm(&self) -> Vec<(f64, f64, &SegmentSpec)> {
        let mut z = 0.0;
        self.shaft
            .segments
            .iter()
            .map(|s| {
                let start = z;
                z += s.length_mm;
                (start, z, s)
            })
            .collect()
    }

    pub fn is_supported(&self) -> bool {
        !self.supports.is_empty()
    }

    /// Top of the Campbell sweep, rpm.
    pub fn campbell_max_speed_rpm(&self) -> f64 {
        self.analysis
            .campbell_max_speed_rpm
            .unwrap_or(self.rig.max_speed_rpm.unwrap_or(0.0) * 5.0 / 3.0)
    }
}

/// The embedded default rig config: the supported etc-prototype machine.
pub const DEFAULT_CONFIG: &str = include_str!("../../rig-configs/etc-prototype.toml");
/// How the embedded default is named in messages.
pub const DEFAULT_CONFIG_NAME: &str = "rig-configs/etc-prototype.toml (embedded default)";

/// The committed rig configs, embedded: a recording that carries none is analysed with the
/// one its session record names (`rig`), as its file name and text.
pub const EMBEDDED_CONFIGS: [(&str, &str); 3] = [
    ("rig-configs/etc-prototype.toml", DEFAULT_CONFIG),
    (
        "rig-configs/free-free.toml",
        include_str!("../../rig-configs/free-free.toml"),
    ),
    (
        "rig-configs/free-free-spacer.toml",
        include_str!("../../rig-configs/free-free-spacer.toml"),
    ),
];

/// The embedded rig config whose `rig.name` is `rig`, with its file name; `Err` says which
/// names there are.
pub fn embedded_named(rig: &str) -> Result<(RigConfig, &'static str), String> {
    let mut names = Vec::new();
    for (file, text) in EMBEDDED_CONFIGS {
        let origin = PathBuf::from(format!("{file} (embedded)"));
        let config = RigConfig::parse(text, &origin).map_err(|e| e.to_string())?;
        if config.rig.name == rig {
            return Ok((config, file));
        }
        names.push(config.rig.name);
    }
    Err(format!(
        "no embedded rig config is named '{rig}' (embedded: {})",
        names.join(", ")
    ))
}

impl RigConfig {
    /// Position (mm) of a named measurement point.
    pub fn point_mm(&self, name: &str) -> Option<f64> {
        self.measurement_points
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.position_mm)
    }

    /// The first channel with `role`.
    pub fn channel(&self, role: crate::signal::ChannelRole) -> Option<&ChannelSpec> {
        self.channels.iter().find(|c| c.role == role)
    }
}

/// Applies `key.path=value` overrides to config text (value in TOML syntax; a bare word is
/// taken as a string) and returns the new text, which is what a recording then attaches: the
/// text as written, comments and layout kept, with only the overridden values changed
/// (`toml_edit`).
pub fn apply_overrides(
    text: &str,
    origin: &Path,
    overrides: &[String],
) -> Result<String, ConfigError> {
    if overrides.is_empty() {
        return Ok(text.to_string());
    }
    let perr = |message: String| ConfigError::Parse {
        file: origin.to_path_buf(),
        message,
    };
    let mut doc: toml_edit::DocumentMut = text.parse().map_err(|e| perr(format!("{e}")))?;
    for o in overrides {
        let (path, value) = o
            .split_once('=')
            .ok_or_else(|| perr(format!("--set '{o}': expected key.path=value")))?;
        let value = override_value(value);
        let keys: Vec<&str> = path.trim().split('.').collect();
        let mut at: &mut dyn toml_edit::TableLike = doc.as_table_mut();
        for (depth, k) in keys.iter().enumerate() {
            // `name[i]` picks the i-th table of an array of tables, e.g. `channels[1].range`
            let (name, index) = match k.split_once('[') {
                Some((n, rest)) => {
                    let i = rest
                        .strip_suffix(']')
                        .and_then(|i| i.parse::<usize>().ok())
                        .ok_or_else(|| perr(format!("--set '{o}': bad index in '{k}'")))?;
                    (n, Some(i))
                }
                None => (*k, None),
            };
            let last = depth + 1 == keys.len();
            let no_entry = |i: usize| perr(format!("--set '{o}': '{name}' has no entry {i}"));
            let not_table = || perr(format!("--set '{o}': '{k}' is not a table"));
            match (index, last) {
                (None, true) => {
                    let entry = at.entry(name).or_insert(toml_edit::Item::None);
                    set_keeping_comment(entry, value);
                    break;
                }
                (None, false) => {
                    at = at
                        .entry(name)
                        .or_insert(toml_edit::table())
                        .as_table_like_mut()
                        .ok_or_else(not_table)?;
                }
                (Some(i), true) => {
                    let entry = at.get_mut(name).ok_or_else(|| no_entry(i))?;
                    match entry {
                        toml_edit::Item::ArrayOfTables(a) => {
                            let toml_edit::Value::InlineTable(table) = value else {
                                return Err(not_table());
                            };
                            let table = table.into_table();
                            *a.get_mut(i).ok_or_else(|| no_entry(i))? = table;
                        }
                        toml_edit::Item::Value(toml_edit::Value::Array(a)) => {
                            *a.get_mut(i).ok_or_else(|| no_entry(i))? = value;
                        }
                        _ => return Err(no_entry(i)),
                    }
                    break;
                }
                (Some(i), false) => {
                    let entry = at.get_mut(name).ok_or_else(|| no_entry(i))?;
                    at = match entry {
                        toml_edit::Item::ArrayOfTables(a) => {
                            a.get_mut(i).ok_or_else(|| no_entry(i))?
                                as &mut dyn toml_edit::TableLike
                        }
                        toml_edit::Item::Value(toml_edit::Value::Array(a)) => a
                            .get_mut(i)
                            .and_then(toml_edit::Value::as_inline_table_mut)
                            .ok_or_else(|| no_entry(i))?,
                        _ => return Err(no_entry(i)),
                    };
                }
            }
        }
    }
    Ok(doc.to_string())
}

/// The value of an override: TOML syntax, or the text as a string when it is not.
fn override_value(text: &str) -> toml_edit::Value {
    format!("v = {text}")
        .parse::<toml_edit::DocumentMut>()
        .ok()
        .and_then(|mut d| d.remove("v"))
        .and_then(|item| item.into_value().ok())
        .map_or_else(|| text.into(), |v| v.decorated(" ", ""))
}

/// Puts `value` in `entry`, keeping the comment that followed the value it replaces.
fn set_keeping_comment(entry: &mut toml_edit::Item, mut value: toml_edit::Value) {
    if let Some(old) = entry.as_value() {
        *value.decor_mut() = old.decor().clone();
    }
    *entry = toml_edit::Item::Value(value);
}

impl crate::session::Session {
    /// The session of a rig acquiring live or from a log (`source`: `can`, `candump`): the
    /// test and its measurement points from `[test]` (a run-up when the config names none).
    pub fn from_config(config: &RigConfig, config_toml: &str, source: &str, start_ns: u64) -> Self {
        let point = |name: &Option<String>| name.as_ref().and_then(|n| config.point_mm(n));
        let test = config.test.as_ref();
        Self {
            test: test.map_or(crate::session::TestKind::Runup, |t| t.kind),
            rig: config.rig.name.clone(),
            excitation_point_mm: test.and_then(|t| point(&t.excitation_point)),
            response_point_mm: test.and_then(|t| point(&t.response_point)),
            source: source.into(),
            start_ns,
            config_toml: config_toml.to_string(),
            extra: BTreeMap::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_override_changes_its_value_and_keeps_every_comment() {
        let text = "# the bench\n[rig]\nname = \"a\" # its name\nmax_speed_rpm = 150000.0\n\n\
                    [[channels]] # first\nrange = 10.0 # V\n";
        let o = [
            "rig.name=b".to_string(),
            "channels[0].range=50.0".to_string(),
            "daq.sample_rate_hz=25600".to_string(),
        ];
        let out = super::apply_overrides(text, std::path::Path::new("x.toml"), &o).unwrap();
        assert_eq!(
            out,
            "# the bench\n[rig]\nname = \"b\" # its name\nmax_speed_rpm = 150000.0\n\n\
             [[channels]] # first\nrange = 50.0 # V\n\n[daq]\nsample_rate_hz = 25600\n"
        );
    }
}
