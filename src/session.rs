//! The session contract: what kind of test a recording holds, of which rig, at which points,
//! from which source, with which rig config. One typed value, written into a recording's
//! `spinrig.session` metadata record by `Session::metadata` and read back by
//! `Session::from_metadata`; nothing else parses those strings.

use std::collections::BTreeMap;

/// Name of the session metadata record.
pub const SESSION_METADATA: &str = "spinrig.session";
/// Name of the rig config attachment.
pub const CONFIG_ATTACHMENT: &str = "rig-config.toml";

/// The kind of test a session records.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TestKind {
    Hammer,
    Runup,
}

impl TestKind {
    pub fn as_str(self) -> &'static str {
        match self {
            TestKind::Hammer => "hammer",
            TestKind::Runup => "runup",
        }
    }
}

/// Why a `spinrig.session` record cannot be read as a session.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SessionError {
    #[error("spinrig.session has no `test` (hammer or runup)")]
    NoTest,
    #[error("spinrig.session: test '{0}' is neither hammer nor runup")]
    UnknownTest(String),
    #[error("spinrig.session: {key} = '{value}' is not a number")]
    NotANumber { key: &'static str, value: String },
    #[error("spinrig.session: a hammer session needs {0} (the measurement point, mm)")]
    NoPoint(&'static str),
}

/// A session: the test, its rig and points, where the samples come from, the config.
#[derive(Clone, Debug, PartialEq)]
pub struct Session {
    pub test: TestKind,
    /// Rig config name (`[rig] name`).
    pub rig: String,
    /// Hammer tests: where the rotor is hit and where the response is measured, mm from the
    /// shaft's left end.
    pub excitation_point_mm: Option<f64>,
    pub response_point_mm: Option<f64>,
    /// Where the samples came from: `sim`, `can`, `candump`, `mcap`.
    pub source: String,
    /// Acquisition start, ns since the Unix epoch.
    pub start_ns: u64,
    /// The rig config as TOML text, attached to the recording (empty: none attached).
    pub config_toml: String,
    /// Further keys of the metadata record, kept as written.
    pub extra: BTreeMap<String, String>,
}

const KEYS: [&str; 6] = [
    "test",
    "rig",
    "excitation_point_mm",
    "response_point_mm",
    "source",
    "start_ns",
];

impl Session {
    /// Reads a `spinrig.session` record (and the attached config text, `""` if none).
    pub fn from_metadata(
        meta: &BTreeMap<String, String>,
        config_toml: &str,
    ) -> Result<Self, SessionError> {
        let test = match meta.get("test").map(String::as_str) {
            Some("hammer") => TestKind::Hammer,
            Some("runup") => TestKind::Runup,
            Some(other) => return Err(SessionError::UnknownTest(other.into())),
            None => return Err(SessionError::NoTest),
        };
        let number = |key: &'static str| -> Result<Option<f64>, SessionError> {
            meta.get(key)
                .map(|v| {
                    v.trim()
                        .parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| SessionError::NotANumber {
                            key,
                            value: v.clone(),
                        })
                })
                .transpose()
        };
        let session = Session {
            test,
            rig: meta.get("rig").cloned().unwrap_or_default(),
            excitation_point_mm: number("excitation_point_mm")?,
            response_point_mm: number("response_point_mm")?,
            source: meta.get("source").cloned().unwrap_or_default(),
            start_ns: match meta.get("start_ns") {
                None => 0,
                Some(v) => v.trim().parse().map_err(|_| SessionError::NotANumber {
                    key: "start_ns",
                    value: v.clone(),
                })?,
            },
            config_toml: config_toml.to_string(),
            extra: meta
                .iter()
                .filter(|(k, _)| !KEYS.contains(&k.as_str()))
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
        };
        session.points()?;
        Ok(session)
    }

    /// A hammer session's (excitation, response) points, mm.
    pub fn points(&self) -> Result<Option<(f64, f64)>, SessionError> {
        if self.test != TestKind::Hammer {
            return Ok(None);
        }
        let e = self
            .excitation_point_mm
            .ok_or(SessionError::NoPoint("excitation_point_mm"))?;
        let r = self
            .response_point_mm
            .ok_or(SessionError::NoPoint("response_point_mm"))?;
        Ok(Some((e, r)))
    }

    /// The metadata record as it stands (what a reader of the file finds).
    pub fn fields(&self) -> BTreeMap<String, String> {
        let mut m = self.extra.clone();
        m.insert("test".into(), self.test.as_str().into());
        m.insert("rig".into(), self.rig.clone());
        m.insert("source".into(), self.source.clone());
        m.insert("start_ns".into(), self.start_ns.to_string());
        if let Some(x) = self.excitation_point_mm {
            m.insert("excitation_point_mm".into(), x.to_string());
        }
        if let Some(x) = self.response_point_mm {
            m.insert("response_point_mm".into(), x.to_string());
        }
        m
    }

    /// The metadata record a recorder of this build writes.
    pub fn metadata(&self) -> BTreeMap<String, String> {
        let mut m = self.fields();
        m.insert(
            "writer".into(),
            format!("spinrig {}", env!("CARGO_PKG_VERSION")),
        );
        m.insert("config_attachment".into(), CONFIG_ATTACHMENT.into());
        m
    }
}

/// The UTC date and time of `t_ns` (ns since the Unix epoch), `2026-12-18 15:14:43 UTC`.
pub fn utc_date(t_ns: u64) -> String {
    utc(
        t_ns,
        time::macros::format_description!("[year]-[month]-[day] [hour]:[minute]:[second] UTC"),
    )
}

/// `utc_date` as a file-name part, `2026-12-18T15-14-43Z`: it sorts as the time does and needs
/// no quoting in a shell.
pub fn utc_file_stamp(t_ns: u64) -> String {
    utc(
        t_ns,
        time::macros::format_description!("[year]-[month]-[day]T[hour]-[minute]-[second]Z"),
    )
}

fn utc(t_ns: u64, format: &[time::format_description::BorrowedFormatItem<'_>]) -> String {
    // every u64 of nanoseconds is a date `time` can format (up to the year 2554)
    time::OffsetDateTime::from_unix_timestamp_nanos(i128::from(t_ns))
        .ok()
        .and_then(|t| t.format(format).ok())
        .unwrap_or_else(|| format!("{t_ns}ns"))
}

impl serde::Serialize for Session {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.fields().serialize(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_in_utc_as_text_and_as_file_names() {
        // the values the hand-written civil calendar gave: a new year, a leap day
        assert_eq!(
            utc_date(1_767_225_600_000_000_000),
            "2026-01-01 00:00:00 UTC"
        );
        assert_eq!(utc_date(951_782_400_000_000_000), "2000-02-29 00:00:00 UTC");
        assert_eq!(
            utc_file_stamp(1_797_606_883_224_874_489),
            "2026-12-18T15-14-43Z"
        );
        assert_eq!(utc_file_stamp(0), "1970-01-01T00-00-00Z");
        assert_eq!(utc_file_stamp(u64::MAX), "2554-07-21T23-34-33Z");
    }

    #[test]
    fn a_session_read_back_is_the_session_written() {
        let s = Session {
            test: TestKind::Hammer,
            rig: "free-free".into(),
            excitation_point_mm: Some(93.0),
            response_point_mm: Some(0.0),
            source: "sim".into(),
            start_ns: 1_767_225_600_000_000_000,
            config_toml: "[rig]\n".into(),
            extra: BTreeMap::from([("operator".into(), "jd".into())]),
        };
        let back = Session::from_metadata(&s.metadata(), "[rig]\n").unwrap();
        assert_eq!(back.excitation_point_mm, Some(93.0));
        assert_eq!(back.start_ns, s.start_ns);
        assert_eq!(back.extra.get("operator").map(String::as_str), Some("jd"));
        assert_eq!(back.fields(), {
            let mut m = s.fields();
            m.insert(
                "writer".into(),
                format!("spinrig {}", env!("CARGO_PKG_VERSION")),
            );
            m.insert("config_attachment".into(), CONFIG_ATTACHMENT.into());
            m
        });
    }

    #[test]
    fn a_record_that_is_no_session_says_which_field() {
        let meta = |pairs: &[(&str, &str)]| {
            pairs
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect::<BTreeMap<_, _>>()
        };
        assert_eq!(
            Session::from_metadata(&meta(&[("rig", "x")]), ""),
            Err(SessionError::NoTest)
        );
        assert_eq!(
            Session::from_metadata(&meta(&[("test", "burst")]), ""),
            Err(SessionError::UnknownTest("burst".into()))
        );
        assert_eq!(
            Session::from_metadata(
                &meta(&[("test", "hammer"), ("excitation_point_mm", "left")]),
                ""
            ),
            Err(SessionError::NotANumber {
                key: "excitation_point_mm",
                value: "left".into()
            })
        );
        assert_eq!(
            Session::from_metadata(
                &meta(&[("test", "hammer"), ("excitation_point_mm", "3")]),
                ""
            ),
            Err(SessionError::NoPoint("response_point_mm"))
        );
    }
}
