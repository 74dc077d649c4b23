//! Reads a table of values measured elsewhere (`spinrig diagnose --measured`) into diagnosis
//! sessions: the TOML file, its checks with the field named, and each entry's rig config (an
//! embedded one by its rig name, or a file beside the table). The format is
//! `diagnose::table`'s.

use crate::config::RigConfig;
use crate::diagnose::table::{Entry, RigRef, TableFile};
use crate::diagnose::{MeasuredSession, Measurement};
use std::path::Path;

/// One session per entry of the table at `path`, labelled by the file, the entry and its
/// source; errors name the file and the field.
pub fn sessions(path: &Path) -> Result<Vec<MeasuredSession>, String> {
    let file = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{file}: cannot read: {e}"))?;
    let table: TableFile = toml::from_str(&text).map_err(|e| format!("{file}: {e}"))?;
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
        let entry: Entry = entry.map_err(|e| format!("{file}: {e}"))?;
        rig.check(&field).map_err(|e| format!("{file}: {e}"))?;
        let config = config_of(rig, dir).map_err(|e| format!("{file}: {field}: {e}"))?;
        out.push(MeasuredSession {
            label: format!("{name} {field} ({source})"),
            config,
            measurement: Measurement::Table(entry),
        });
    }
    if out.is_empty() {
        return Err(format!(
            "{file}: no entry (give [[free_free]] or [[critical_speed]] tables)"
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
