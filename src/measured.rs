//! Reads a table of values measured elsewhere (`spinrig diagnose --measured`) into diagnosis
//! sessions: the TOML file, its checks with the field named, and each entry's rig config (an
//! embedded one by its rig name, or a file beside the table). The format is
//! `diagnose::table`'s.

use crate::config::RigConfig;
use crate::diagnose::table::{Entry, RigRef, TableFile};
use crate::diagnose::{MeasuredSession, Measurement};
use std::path::{Path, PathBuf};

/// Why a table of measured values cannot be read; every one names the file (and the field).
#[derive(Debug, thiserror::Error)]
pub enum MeasuredError {
    #[error("{}: cannot read: {source}", file.display())]
    Read {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {message}", file.display())]
    Table { file: PathBuf, message: String },
    #[error("{}: {source}", file.display())]
    Entry {
        file: PathBuf,
        source: crate::diagnose::table::TableProblem,
    },
}

/// One session per entry of the table at `path`, labelled by the file, the entry and its
/// source; errors name the file and the field.
pub fn sessions(path: &Path) -> Result<Vec<MeasuredSession>, MeasuredError> {
    let file = path.display();
    let text = std::fs::read_to_string(path).map_err(|source| MeasuredError::Read {
        file: path.to_path_buf(),
        source,
    })?;
    let bad = |message: String| MeasuredError::Table {
        file: path.to_path_buf(),
        message,
    };
    let table: TableFile = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map_or(file.to_string(), |n| n.to_string_lossy().into_owned());
    let mut out = Vec::new();
    let entries = table
        .free_free
        .iter()
        .enumerate()
        .map(|(i, e)| {
            (
                format!("free_free[{i}]"),
                &e.rig,
                &e.source,
                e.entry(&format!("free_free[{i}]")),
            )
        })
        .chain(table.critical_speed.iter().enumerate().map(|(i, e)| {
            let field = format!("critical_speed[{i}]");
            (field.clone(), &e.rig, &e.source, e.entry(&field))
        }));
    for (field, rig, source, entry) in entries {
        let in_file = |source| MeasuredError::Entry {
            file: path.to_path_buf(),
            source,
        };
        let entry: Entry = entry.map_err(in_file)?;
        rig.check(&field).map_err(in_file)?;
        let config = config_of(rig, dir).map_err(|e| bad(format!("{field}: {e}")))?;
        out.push(MeasuredSession {
            label: format!("{name} {field} ({source})"),
            config,
            nominal: None,
            measurement: Measurement::Table(entry),
        });
    }
    if out.is_empty() {
        return Err(bad(
            "no entry (give [[free_free]] or [[critical_speed]] tables)".into(),
        ));
    }
    Ok(out)
}

fn config_of(rig: &RigRef, dir: &Path) -> Result<RigConfig, String> {
    match (&rig.rig, &rig.config) {
        (Some(name), _) => crate::config::embedded_named(name).map(|(c, _)| c),
        (None, Some(file)) => RigConfig::load(&dir.join(file)).map_err(|e| e.to_string()),
        (None, None) => Err("no rig given".into()),
    }
}
