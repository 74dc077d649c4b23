//! One acquisition's sinks around the session pipeline: the session file (and the next on
//! SIGHUP), the live view, the results messages, and the session report at the end.

use super::{DaemonError, RunReport};
use crate::analysis::ResultMessage;
use crate::live::LiveView;
use crate::pipeline::checks::{BlockChecks, Checkup};
use crate::pipeline::{ChosenConfig, Processing, SessionResults};
use crate::proto::{IngestEvent, SampleBlock};
use crate::record::Recorder;
use crate::session::Session;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// One acquisition's sinks around the session pipeline: every block recorded, shown live and
/// fed to the session's `Processing`, its results recorded and shown, the session report at
/// the end. The daemon's loop drives one; benchmarks drive one directly.
pub struct Acquisition {
    session: Session,
    processing: Processing,
    pub(super) recorder: Recorder<BufWriter<File>>,
    dir: PathBuf,
    path: PathBuf,
    file_index: usize,
    files: Vec<String>,
    last_t0_ns: u64,
    blocks: u64,
    skipped: u64,
    messages: Vec<(&'static str, ResultMessage)>,
    /// Set when the processing failed (a contradiction of source and config, or a block
    /// that contradicts its channel): the blocks are still recorded, no longer analysed.
    analysis_error: Option<String>,
    checks: BlockChecks,
    found: Vec<IngestEvent>,
    /// Kinds of check events already logged, per channel (the rest are counted).
    logged: std::collections::BTreeSet<(String, String)>,
}

impl Acquisition {
    /// Starts the session's first file in `dir` and its processing (set up from `config`).
    pub fn new(config: &ChosenConfig, session: Session, dir: &Path) -> Result<Self, DaemonError> {
        let processing = Processing::new(config, &session, true)?;
        Self::with_processing(session, processing, dir)
    }

    pub(super) fn with_processing(
        session: Session,
        processing: Processing,
        dir: &Path,
    ) -> Result<Self, DaemonError> {
        let (path, file_index, recorder) = create_in(dir, &session, 1)?;
        tracing::info!(file = %path.display(), test = ?session.test, "recording");
        Ok(Self {
            session,
            processing,
            recorder,
            dir: dir.to_path_buf(),
            path,
            file_index,
            files: Vec::new(),
            last_t0_ns: 0,
            blocks: 0,
            skipped: 0,
            messages: Vec::new(),
            analysis_error: None,
            checks: BlockChecks::default(),
            found: Vec::new(),
            logged: Default::default(),
        })
    }

    /// A block checked against its channel (`pipeline::checks`), recorded and shown live
    /// (every block that keeps the recording contract reaches the file, analysed or not);
    /// what to analyse of it (`None`: nothing).
    pub(super) fn ingest(
        &mut self,
        b: &SampleBlock,
        live: &mut Option<LiveView>,
        report: &mut RunReport,
    ) -> Result<Option<Checkup>, DaemonError> {
        let checkup = match self.checks.check(b, &mut self.found) {
            Ok(v) => v,
            Err(e) => {
                // it breaks the recording contract, so it cannot be recorded; the session's
                // analysis stops, its recording goes on, and the run ends with exit 2
                report.rejected_blocks += 1;
                if self.analysis_error.is_none() {
                    tracing::error!("the session is recorded but no longer analysed: {e}");
                    self.analysis_error = Some(e.to_string());
                }
                report.source_error.get_or_insert_with(|| e.to_string());
                return Ok(None);
            }
        };
        self.last_t0_ns = b.t0_ns;
        self.recorder.write_block(b)?;
        self.blocks += 1;
        report.blocks += 1;
        report.samples += b.samples.len() as u64;
        if let Some(l) = live.as_mut() {
            l.block(b)?;
        }
        for e in self.found.drain(..) {
            report.ingest_events += e.count;
            if self.logged.insert((e.channel.clone(), e.kind.clone())) {
                tracing::warn!(channel = %e.channel, kind = %e.kind, "{} (further ones are counted)", e.detail);
            }
        }
        Ok(Some(checkup))
    }

    /// One block: checked, recorded, shown, and analysed unless `analyse` is false (the loop
    /// is behind), the results recorded and shown.
    pub fn block(
        &mut self,
        b: &SampleBlock,
        analyse: bool,
        live: &mut Option<LiveView>,
        report: &mut RunReport,
    ) -> Result<(), DaemonError> {
        let Some(checkup) = self.ingest(b, live, report)? else {
            return Ok(());
        };
        if self.analysis_error.is_some() || !analyse {
            self.skipped += 1;
            report.skipped_analysis += 1;
            return Ok(());
        }
        let Some(used) = checkup.apply(b) else {
            return Ok(());
        };
        if let Err(e) = self
            .processing
            .push_checked(&used, checkup.finite, &mut self.messages)
        {
            tracing::error!("the session is recorded but no longer analysed: {e}");
            self.analysis_error = Some(e.to_string());
        }
        self.emit(live, report, b.t0_ns)
    }

    /// The operator's line: speed, or hits and the comparison's verdict.
    pub fn status(&self) -> &str {
        self.processing.status()
    }

    /// Closes the current file and continues in the next (SIGHUP).
    pub(super) fn next_file(&mut self) -> Result<(), DaemonError> {
        let (next, index, recorder) = create_in(&self.dir, &self.session, self.file_index + 1)?;
        let stats = std::mem::replace(&mut self.recorder, recorder).finish()?;
        tracing::info!(file = %self.path.display(), blocks = stats.blocks, "session file closed (SIGHUP)");
        self.files.push(self.path.display().to_string());
        self.file_index = index;
        self.path = next;
        Ok(())
    }

    /// Results messages to the recorder and the live view.
    fn emit(
        &mut self,
        live: &mut Option<LiveView>,
        report: &mut RunReport,
        t_ns: u64,
    ) -> Result<(), DaemonError> {
        for (topic, m) in self.messages.drain(..) {
            if let ResultMessage::Critical(c) = &m {
                tracing::info!(
                    measured_rpm = c.measured_rpm,
                    predicted_rpm = c.predicted_rpm,
                    passed = c.passed,
                    "critical speed"
                );
            }
            self.recorder.write_result(topic, &m, t_ns)?;
            if let Some(l) = live.as_mut() {
                l.result(topic, &m, t_ns)?;
            }
            report.results_messages += 1;
        }
        Ok(())
    }

    /// Finishes the acquisition: the analysis' last results, the file's summary and index,
    /// and the session report (`<first file>.report.json`).
    pub fn finish(
        mut self,
        live: &mut Option<LiveView>,
        report: &mut RunReport,
    ) -> Result<(), DaemonError> {
        // the results are written straight from their structs: a JSON tree of an hour's cuts
        // would take hundreds of MB
        let results = match &self.analysis_error {
            Some(_) => None,
            None => match self.processing.finish(&mut self.messages) {
                Ok(r) => Some(r),
                Err(e) => {
                    tracing::error!("the session is recorded but not analysed: {e}");
                    self.analysis_error = Some(e.to_string());
                    None
                }
            },
        };
        let t = self.last_t0_ns;
        // a failed write (a full disk, a refused permission) still leaves a session report if
        // the disk takes one: it names the files and the failure, then the failure is returned
        let emitted = self.emit(live, report, t);
        let finished = match emitted {
            Ok(()) => self.recorder.finish().map_err(DaemonError::from),
            Err(e) => Err(e),
        };
        match &finished {
            Ok(stats) => tracing::info!(
                file = %self.path.display(),
                blocks = stats.blocks,
                "session file finished"
            ),
            Err(e) => tracing::error!(
                file = %self.path.display(),
                "the session file could not be finished: {e}; `spinrig recover` restores what reached the disk"
            ),
        }
        let record_error = finished.as_ref().err().map(ToString::to_string);
        self.files.push(self.path.display().to_string());
        let report_path = self
            .files
            .first()
            .map_or_else(|| self.path.clone(), PathBuf::from)
            .with_extension("report.json");
        #[derive(serde::Serialize)]
        struct SessionReport<'a> {
            rig: &'a str,
            test: &'a str,
            source: &'a str,
            start_ns: u64,
            files: &'a [String],
            blocks: u64,
            skipped_analysis: u64,
            #[serde(skip_serializing_if = "Option::is_none")]
            analysis_error: Option<&'a str>,
            #[serde(skip_serializing_if = "Option::is_none")]
            record_error: Option<&'a str>,
            results: Option<&'a SessionResults>,
        }
        let doc = SessionReport {
            rig: &self.session.rig,
            test: self.session.test.as_str(),
            source: &self.session.source,
            start_ns: self.session.start_ns,
            files: &self.files,
            blocks: self.blocks,
            skipped_analysis: self.skipped,
            analysis_error: self.analysis_error.as_deref(),
            record_error: record_error.as_deref(),
            results: results.as_ref(),
        };
        // staged: a report the disk cannot take whole is not left behind half written
        let write = || -> std::io::Result<()> {
            let staged = crate::output::Staged::new(&report_path);
            let mut w = BufWriter::new(File::create(staged.partial())?);
            serde_json::to_writer_pretty(&mut w, &doc)?;
            std::io::Write::flush(&mut w)?;
            drop(w);
            staged.commit()
        };
        let written = write().map_err(|source| DaemonError::Report {
            file: report_path.clone(),
            source,
        });
        report.files.extend(self.files);
        if written.is_ok() {
            report.reports.push(report_path.display().to_string());
        }
        // the recorder's failure comes first; a report that failed after it is logged
        match (finished, written) {
            (Err(e), Err(r)) => {
                tracing::error!("{r}");
                Err(e)
            }
            (Err(e), Ok(())) => Err(e),
            (Ok(_), w) => w,
        }
    }
}

/// Starts the session file `path` in `dir`; a record directory that vanished while the daemon
/// ran is made again (the file being closed stays where it was opened).
fn create_in(
    dir: &Path,
    session: &Session,
    first: usize,
) -> Result<(PathBuf, usize, Recorder<BufWriter<File>>), DaemonError> {
    if !dir.is_dir() {
        tracing::warn!(dir = %dir.display(), "the record directory is gone; making it again");
        std::fs::create_dir_all(dir).map_err(|source| crate::record::RecordError::Create {
            file: dir.to_path_buf(),
            source,
        })?;
    }
    // the name holds the start to the second: a session begun in the same second as one
    // already in `dir` (a quick restart) takes the next free number, never the other's file
    let mut n = first;
    loop {
        let path = file_for(dir, session, n);
        match Recorder::create_new(&path, session) {
            Ok(recorder) => return Ok((path, n, recorder)),
            Err(crate::record::RecordError::Create { source, .. })
                if source.kind() == std::io::ErrorKind::AlreadyExists && n < first + 999 =>
            {
                n += 1;
            }
            Err(e) => return Err(e.into()),
        }
    }
}

/// Session file `n` of `session` in `dir`: `<rig>_<UTC start>_<n>.mcap`, e.g.
/// `etc-prototype_2026-12-18T15-14-43Z_001.mcap`, so that a directory listed by name is
/// listed by time. The rig's name comes from a config or a recording: only its letters,
/// digits, `.`, `_` and `-` are kept (any other character becomes `-`, and leading dots and
/// dashes go), so that the file stays in `dir` and needs no quoting.
pub(super) fn file_for(dir: &Path, session: &Session, n: usize) -> PathBuf {
    dir.join(format!(
        "{}_{}_{n:03}.mcap",
        file_part(&session.rig),
        crate::session::utc_file_stamp(session.start_ns)
    ))
}

/// `name` as a plain file-name part (see `file_for`); `session` when nothing is left.
fn file_part(name: &str) -> String {
    let kept: String = name
        .chars()
        .map(
            |c| match c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                true => c,
                false => '-',
            },
        )
        .collect();
    match kept.trim_start_matches(['.', '-']) {
        "" => "session".into(),
        rest => rest.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rig_name_never_takes_a_session_file_out_of_its_directory() {
        let dir = Path::new("/var/lib/spinrig");
        for (rig, part) in [
            ("etc-prototype", "etc-prototype"),
            ("../escaped", "escaped"),
            ("../../etc/cron.d/x", "etc-cron.d-x"),
            ("/abs/path", "abs-path"),
            ("..", "session"),
            ("", "session"),
            ("rig with spaces", "rig-with-spaces"),
            ("-rf", "rf"),
        ] {
            let session = Session {
                test: crate::session::TestKind::Runup,
                rig: rig.into(),
                excitation_point_mm: None,
                response_point_mm: None,
                source: "sim".into(),
                start_ns: 7,
                config_toml: String::new(),
                extra: Default::default(),
            };
            let path = file_for(dir, &session, 1);
            assert_eq!(path.parent(), Some(dir), "{rig}");
            assert_eq!(
                path.file_name().and_then(|n| n.to_str()),
                Some(format!("{part}_1970-01-01T00-00-00Z_001.mcap").as_str()),
                "{rig}"
            );
        }
    }

    #[test]
    fn a_session_begun_in_the_same_second_takes_the_next_number() {
        let dir = tempfile::tempdir().unwrap();
        let session = Session {
            test: crate::session::TestKind::Runup,
            rig: "etc-prototype".into(),
            excitation_point_mm: None,
            response_point_mm: None,
            source: "sim".into(),
            start_ns: 1_797_606_883_224_874_489,
            config_toml: String::new(),
            extra: Default::default(),
        };
        let taken = dir
            .path()
            .join("etc-prototype_2026-12-18T15-14-43Z_001.mcap");
        std::fs::write(&taken, b"an earlier session").unwrap();
        let (path, n, recorder) = create_in(dir.path(), &session, 1).unwrap();
        drop(recorder);
        assert_eq!(n, 2);
        assert_eq!(
            path.file_name().and_then(|n| n.to_str()),
            Some("etc-prototype_2026-12-18T15-14-43Z_002.mcap")
        );
        assert_eq!(std::fs::read(&taken).unwrap(), b"an earlier session");
    }
}
