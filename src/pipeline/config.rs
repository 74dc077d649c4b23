//! Which rig config analyses a session, one rule for every command (`choose_config`): what
//! a command was given (`GivenConfig`, also per recording), and what was chosen
//! (`ChosenConfig`, with its embedded model built once and shared).

use super::PipelineError;
use crate::config::{ConfigError, RigConfig};
use crate::fem::FemError;
use crate::rig::RigModel;
use crate::session::{CONFIG_ATTACHMENT, Session};
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

/// The rig config a command was given for its recordings: a file (`--config`) and
/// overrides (`--set`), either or both.
#[derive(Clone, Debug, Default)]
pub struct GivenConfig {
    /// The file and its text.
    pub file: Option<(PathBuf, String)>,
    pub overrides: Vec<String>,
}

impl GivenConfig {
    /// Reads `file` (if any): a missing or unreadable file is an error naming it.
    pub fn load(file: Option<&Path>, overrides: &[String]) -> Result<Self, ConfigError> {
        let file = file
            .map(|p| {
                std::fs::read_to_string(p)
                    .map(|t| (p.to_path_buf(), t))
                    .map_err(|source| ConfigError::Read {
                        file: p.to_path_buf(),
                        source,
                    })
            })
            .transpose()?;
        Ok(Self {
            file,
            overrides: overrides.to_vec(),
        })
    }

    /// A config given as a parsed value (tests, the blind cases).
    pub fn text(origin: &Path, text: &str) -> Self {
        Self {
            file: Some((origin.to_path_buf(), text.to_string())),
            overrides: Vec::new(),
        }
    }

    pub fn is_given(&self) -> bool {
        self.file.is_some() || !self.overrides.is_empty()
    }

    /// The config of a command that reads no recording (`simulate`, `run`, `predict`): the
    /// given file, else the embedded default rig, with the overrides.
    pub fn chosen(&self) -> Result<ChosenConfig, PipelineError> {
        choose_config(Path::new("(no recording)"), None, self, None)
    }

    /// Each recording's config from `--config` specs: `CONFIG` for every one,
    /// `RECORDING=CONFIG` for one (by its path as given or its file name), with the
    /// `overrides` for every one.
    pub fn per_file(
        specs: &[String],
        overrides: &[String],
        files: &[PathBuf],
    ) -> Result<Vec<Self>, PipelineError> {
        let load = |path: Option<&Path>| Self::load(path, overrides).map_err(PipelineError::from);
        let mut out: Vec<Option<Self>> = vec![None; files.len()];
        let mut every: Option<Self> = None;
        for spec in specs {
            let target = spec.split_once('=').filter(|_| !Path::new(spec).is_file());
            let Some((recording, config)) = target else {
                if every.is_some() {
                    return Err(PipelineError::Usage(format!(
                        "--config {spec}: a config for every recording was given twice (use RECORDING=CONFIG for one)"
                    )));
                }
                every = Some(load(Some(Path::new(spec)))?);
                continue;
            };
            let matches: Vec<usize> = files
                .iter()
                .enumerate()
                .filter(|(_, f)| {
                    f.as_os_str() == recording
                        || f.file_name()
                            .is_some_and(|n| n == std::ffi::OsStr::new(recording))
                })
                .map(|(i, _)| i)
                .collect();
            let [i] = matches[..] else {
                return Err(PipelineError::Usage(format!(
                    "--config {spec}: '{recording}' is {} of the recordings given",
                    if matches.is_empty() {
                        "none"
                    } else {
                        "more than one"
                    }
                )));
            };
            out[i] = Some(load(Some(Path::new(config)))?);
        }
        let none = load(None)?;
        Ok(out
            .into_iter()
            .map(|c| c.or_else(|| every.clone()).unwrap_or_else(|| none.clone()))
            .collect())
    }
}

/// A rig config chosen for a session, with its text (what a re-recording attaches), where it
/// came from (for messages) and its embedded model, built the first time a consumer asks and
/// shared by every consumer of this config and of its clones (the simulator, the analyses).
#[derive(Clone, Debug)]
pub struct ChosenConfig {
    config: RigConfig,
    text: String,
    origin: String,
    model: Arc<OnceLock<Arc<RigModel>>>,
}

impl ChosenConfig {
    /// `config`, parsed from `text`, from `origin`.
    pub fn new(config: RigConfig, text: impl Into<String>, origin: impl Into<String>) -> Self {
        Self {
            config,
            text: text.into(),
            origin: origin.into(),
            model: Arc::default(),
        }
    }

    pub fn config(&self) -> &RigConfig {
        &self.config
    }

    pub fn text(&self) -> &str {
        &self.text
    }

    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// The config's model: built once, then shared.
    pub fn model(&self) -> Result<Arc<RigModel>, FemError> {
        if let Some(m) = self.model.get() {
            return Ok(Arc::clone(m));
        }
        let built = Arc::new(RigModel::build(&self.config)?);
        Ok(Arc::clone(self.model.get_or_init(|| built)))
    }
}

/// The one rule for which config analyses a session: the given file (`--config`), else
/// the config attached to the recording, else the embedded config of the session's rig, else
/// `fallback` (the daemon's own) or the embedded default rig; `--set` overrides apply to
/// whichever it is. `recording` names the session's file in messages.
pub fn choose_config(
    recording: &Path,
    session: Option<&Session>,
    given: &GivenConfig,
    fallback: Option<&ChosenConfig>,
) -> Result<ChosenConfig, PipelineError> {
    let embedded = |rig: &str| {
        crate::config::EMBEDDED_CONFIGS
            .iter()
            .find(|(_, text)| embedded_rig_name(text).as_deref() == Some(rig))
    };
    let (text, origin) = if let Some((path, text)) = &given.file {
        (text.clone(), path.clone())
    } else if let Some(s) = session.filter(|s| !s.config_toml.is_empty()) {
        (
            s.config_toml.clone(),
            PathBuf::from(format!("{}:{CONFIG_ATTACHMENT}", recording.display())),
        )
    } else if let Some((name, text)) = session.and_then(|s| embedded(&s.rig)) {
        tracing::info!(file = %recording.display(), config = name, "no rig config attached: using the embedded config of the session's rig");
        (
            text.to_string(),
            PathBuf::from(format!("{name} (embedded)")),
        )
    } else if let Some(f) = fallback {
        if given.overrides.is_empty() {
            return Ok(f.clone());
        }
        (f.text.clone(), PathBuf::from(&f.origin))
    } else if let Some(s) = session {
        let names: Vec<String> = crate::config::EMBEDDED_CONFIGS
            .iter()
            .filter_map(|(_, t)| embedded_rig_name(t))
            .collect();
        return Err(PipelineError::Setup(format!(
            "no rig config: the recording has none attached, none was given (--config), and no embedded rig config is named '{}' (embedded: {})",
            s.rig,
            names.join(", ")
        )));
    } else {
        (
            crate::config::DEFAULT_CONFIG.to_string(),
            PathBuf::from(crate::config::DEFAULT_CONFIG_NAME),
        )
    };
    let text = crate::config::apply_overrides(&text, &origin, &given.overrides)?;
    let config = RigConfig::parse(&text, &origin)?;
    Ok(ChosenConfig::new(
        config,
        text,
        origin.display().to_string(),
    ))
}

/// `[rig] name` of an embedded config's text.
fn embedded_rig_name(text: &str) -> Option<String> {
    let value: toml::Table = toml::from_str(text).ok()?;
    Some(value.get("rig")?.get("name")?.as_str()?.to_string())
}
