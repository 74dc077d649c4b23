//! Exports of a session's results for other tools: UFF 58 (the FRF and its coherence, as modal
//! software and pyuff read them) and CSV tables (hammer tests and run-ups).

use crate::analysis::{FrfReport, HammerResults, RunupResults};
use crate::pipeline::SessionResults;
use crate::plots::PlotError;
use crate::replay::ReplayReport;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("export: say what to write: --uff OUT, --csv DIR and/or --plots DIR")]
    NothingAsked,
    /// The session has nothing of the kind asked for.
    #[error("{file}: {message}")]
    Unfit { file: PathBuf, message: String },
    #[error("{}: {source}", path.display())]
    Write { path: PathBuf, source: io::Error },
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error(transparent)]
    Replay(#[from] crate::replay::ReplayError),
}

/// What `spinrig export` is asked to write.
#[derive(Clone, Debug, Default)]
pub struct ExportTargets {
    /// The averaged H1 and its coherence as UFF 58.
    pub uff: Option<PathBuf>,
    /// The CSV tables' directory.
    pub csv: Option<PathBuf>,
    /// The plots' directory.
    pub plots: Option<PathBuf>,
}

/// `spinrig export`: the recording at `path` analysed with the config the one rule gives it
/// (`given`, else its own), and what `targets` asks of it written; the files written, in
/// order. Nothing asked is an error before anything is read.
pub fn export(
    path: &Path,
    given: &crate::pipeline::GivenConfig,
    targets: &ExportTargets,
) -> Result<Vec<PathBuf>, ExportError> {
    if targets.uff.is_none() && targets.csv.is_none() && targets.plots.is_none() {
        return Err(ExportError::NothingAsked);
    }
    let report = crate::replay::replay_analysed(path, given)?;
    export_session(path, &report, targets)
}

/// Writes what `targets` asks of the analysed session `report` (of the recording `path`).
fn export_session(
    path: &Path,
    report: &ReplayReport,
    targets: &ExportTargets,
) -> Result<Vec<PathBuf>, ExportError> {
    let unfit = |message: String| ExportError::Unfit {
        file: path.to_path_buf(),
        message,
    };
    let write = |p: &Path| {
        let p = p.to_path_buf();
        move |source: io::Error| ExportError::Write { path: p, source }
    };
    let mut title = format!(
        "{} ({})",
        report.session.get("rig").map_or("", String::as_str),
        path.file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
    );
    let mut written: Vec<PathBuf> = Vec::new();
    match &report.analysis {
        Some(SessionResults::Hammer(results)) => {
            if let Some(out) = &targets.uff {
                let frf = results
                    .frf
                    .as_ref()
                    .ok_or_else(|| unfit("no accepted hit, so no FRF to export".into()))?;
                let session = report
                    .contract
                    .as_ref()
                    .ok_or_else(|| unfit("the recording holds no session".into()))?;
                let (excitation_point_mm, response_point_mm) =
                    session.points().ok().flatten().unwrap_or_default();
                let info = UffInfo {
                    rig: session.rig.clone(),
                    excitation_point_mm,
                    response_point_mm,
                    date: match session.start_ns {
                        0 => String::new(),
                        t => crate::session::utc_date(t),
                    },
                };
                // in place of `out` only once it is whole
                let staged = crate::output::Staged::new(out);
                let file = std::fs::File::create(staged.partial()).map_err(write(out))?;
                let mut w = io::BufWriter::new(file);
                write_uff58(&mut w, frf, &info).map_err(write(out))?;
                w.flush().map_err(write(out))?;
                drop(w);
                staged.commit().map_err(write(out))?;
                written.push(out.clone());
            }
            if let Some(dir) = &targets.csv {
                written.extend(write_csv(dir, results).map_err(write(dir))?);
            }
            if let Some(dir) = &targets.plots {
                title += &format!(
                    ": {}",
                    results
                        .verdict
                        .as_ref()
                        .map_or("no verdict", |v| v.reason.as_str())
                );
                written.extend(crate::plots::hammer_plots(dir, results, &title)?);
            }
        }
        Some(SessionResults::Runup(r)) => {
            if targets.uff.is_some() {
                return Err(unfit(
                    "a run-up has no FRF: --uff is for hammer tests (use --csv or --plots)".into(),
                ));
            }
            if let Some(dir) = &targets.csv {
                written.extend(write_runup_csv(dir, r).map_err(write(dir))?);
            }
            if let Some(dir) = &targets.plots {
                written.extend(crate::plots::runup_plots(dir, r, &title)?);
            }
        }
        None => {
            return Err(unfit(format!(
                "a {} session; export covers hammer tests and run-ups",
                report.session.get("test").map_or("unknown", String::as_str)
            )));
        }
    }
    Ok(written)
}

/// Where the FRF was measured, for the UFF records' headers.
#[derive(Clone, Debug)]
pub struct UffInfo {
    pub rig: String,
    pub excitation_point_mm: f64,
    pub response_point_mm: f64,
    pub date: String,
}

/// The header records (1-11) of one UFF 58 data set.
struct Header<'a> {
    ids: [&'a str; 5],
    func_type: i32,
    rsp_node: i32,
    ref_node: i32,
    ord_type: i32,
    points: usize,
    x0: f64,
    dx: f64,
    /// Abscissa, ordinate, ordinate denominator, z axis: (data type, label, unit).
    axes: [(i32, &'a str, &'a str); 4],
}

impl Header<'_> {
    fn write(&self, w: &mut impl Write) -> io::Result<()> {
        writeln!(w, "{:>6}\n{:>6}{:74}", -1, 58, "")?;
        for id in self.ids {
            let mut s = id.to_string();
            s.truncate(80);
            writeln!(w, "{s:<80}")?;
        }
        // record 6: function type, id, version, load case, response and reference DOF (+X)
        writeln!(
            w,
            "{:>5}{:>10}{:>5}{:>10} {:>10}{:>10}{:>4} {:>10}{:>10}{:>4}",
            self.func_type, 1, 0, 0, "NONE", self.rsp_node, 1, "NONE", self.ref_node, 1
        )?;
        // record 7: ordinate type, points, even spacing, x0, dx, z
        writeln!(
            w,
            "{:>10}{:>10}{:>10}{}{}{}",
            self.ord_type,
            self.points,
            1,
            e13(self.x0),
            e13(self.dx),
            e13(0.0)
        )?;
        for (t, label, unit) in self.axes {
            writeln!(w, "{t:>10}{:>5}{:>5}{:>5} {label:<20} {unit:<20}", 0, 0, 0)?;
        }
        Ok(())
    }
}

/// `%13.5e` as Fortran and C print it (two-digit exponent).
fn e13(x: f64) -> String {
    format!("{:>13}", c_exp(x, 5))
}

/// `%20.11e`.
fn e20(x: f64) -> String {
    format!("{:>20}", c_exp(x, 11))
}

fn c_exp(x: f64, digits: usize) -> String {
    let s = format!("{x:.digits$e}");
    match s.split_once('e') {
        Some((m, e)) => {
            let (sign, e) = match e.strip_prefix('-') {
                Some(e) => ('-', e),
                None => ('+', e),
            };
            format!("{m}e{sign}{e:0>2}")
        }
        None => s,
    }
}

fn values(w: &mut impl Write, v: &[f64]) -> io::Result<()> {
    for chunk in v.chunks(4) {
        for x in chunk {
            write!(w, "{}", e20(*x))?;
        }
        writeln!(w)?;
    }
    writeln!(w, "{:>6}", -1)
}

/// UFF 58 records, ASCII, double precision: H1 (complex accelerance, m/s^2/N) and its
/// coherence, on evenly spaced frequencies.
pub fn write_uff58(w: &mut impl Write, frf: &FrfReport, info: &UffInfo) -> io::Result<()> {
    let n = frf.freq_hz.len();
    let (x0, dx) = match frf.freq_hz.as_slice() {
        [a, b, ..] => (*a, b - a),
        _ => (0.0, 1.0),
    };
    let collocated = (info.excitation_point_mm - info.response_point_mm).abs() < 1e-9;
    let (rsp, refn) = (1, if collocated { 1 } else { 2 });
    let where_ = format!(
        "response at {} mm, excitation at {} mm",
        info.response_point_mm, info.excitation_point_mm
    );
    let h1_id = format!("H1 accelerance, {} hits averaged", frf.hits_averaged);
    let rig = format!("rig {}", info.rig);
    Header {
        ids: [&h1_id, &rig, &info.date, &where_, "spinrig"],
        func_type: 4,
        rsp_node: rsp,
        ref_node: refn,
        ord_type: 6,
        points: n,
        x0,
        dx,
        axes: [
            (18, "Frequency", "Hz"),
            (12, "Acceleration", "m/s^2"),
            (13, "Force", "N"),
            (0, "NONE", "NONE"),
        ],
    }
    .write(w)?;
    let mut data = Vec::with_capacity(2 * n);
    for (re, im) in frf.h1_re.iter().zip(&frf.h1_im) {
        data.push(*re);
        data.push(*im);
    }
    values(w, &data)?;
    Header {
        ids: ["Coherence of H1", &rig, &info.date, &where_, "spinrig"],
        func_type: 6,
        rsp_node: rsp,
        ref_node: refn,
        ord_type: 4,
        points: n,
        x0,
        dx,
        axes: [
            (18, "Frequency", "Hz"),
            (0, "Coherence", "NONE"),
            (0, "NONE", "NONE"),
            (0, "NONE", "NONE"),
        ],
    }
    .write(w)?;
    values(w, &frf.coherence)
}

/// CSV tables of a hammer session: `frf.csv`, `hits.csv`, `modes.csv`, `comparison.csv`.
pub fn write_csv(dir: &std::path::Path, r: &HammerResults) -> io::Result<Vec<std::path::PathBuf>> {
    let mut out = CsvDir::create(dir)?;
    let mut t = Table::new(&[
        "index",
        "time_s",
        "peak_force_n",
        "accepted",
        "reason",
        "coherence_with",
    ])?;
    for h in &r.hits {
        t.cell(h.index)?;
        t.cell(h.time_s)?;
        t.cell(h.peak_force_n)?;
        t.cell(h.accepted)?;
        t.cell(h.reason.as_deref().unwrap_or_default())?;
        t.opt(h.coherence_with)?;
        t.end()?;
    }
    out.write("hits.csv", t)?;
    if let Some(f) = &r.frf {
        // accelerance, m/s^2 per N: the unit is in every column name
        let mut t = Table::new(&[
            "freq_hz",
            "h1_re_m_s2_per_n",
            "h1_im_m_s2_per_n",
            "h2_re_m_s2_per_n",
            "h2_im_m_s2_per_n",
            "hv_re_m_s2_per_n",
            "hv_im_m_s2_per_n",
            "coherence",
            "predicted_re_m_s2_per_n",
            "predicted_im_m_s2_per_n",
        ])?;
        for k in 0..f.freq_hz.len() {
            for column in [
                &f.freq_hz,
                &f.h1_re,
                &f.h1_im,
                &f.h2_re,
                &f.h2_im,
                &f.hv_re,
                &f.hv_im,
                &f.coherence,
                &f.predicted_re,
                &f.predicted_im,
            ] {
                t.opt(column.get(k).copied())?;
            }
            t.end()?;
        }
        out.write("frf.csv", t)?;
    }
    let mut t = Table::new(&[
        "freq_hz",
        "damping_ratio",
        "freq_std_hz",
        "damping_ratio_std",
    ])?;
    for m in &r.modes {
        for v in [
            m.freq_hz,
            m.damping_ratio,
            m.freq_std_hz,
            m.damping_ratio_std,
        ] {
            t.cell(v)?;
        }
        t.end()?;
    }
    out.write("modes.csv", t)?;
    let mut t = Table::new(&["mode", "measured_hz", "predicted_hz", "error_pct"])?;
    for c in &r.comparison {
        t.cell(c.mode)?;
        t.opt(c.measured_hz)?;
        t.cell(c.predicted_hz)?;
        t.opt(c.error_pct)?;
        t.end()?;
    }
    out.write("comparison.csv", t)?;
    Ok(out.written)
}

/// One CSV table as it is written: quoted where a value needs it (RFC 4180, by the `csv`
/// crate), numbers as Rust prints them (the shortest text that reads back to the same value).
struct Table {
    writer: csv::Writer<Vec<u8>>,
    text: String,
}

impl Table {
    fn new(header: &[&str]) -> io::Result<Self> {
        let mut writer = csv::Writer::from_writer(Vec::new());
        writer.write_record(header)?;
        Ok(Self {
            writer,
            text: String::new(),
        })
    }

    /// The next value of the current row.
    fn cell(&mut self, value: impl std::fmt::Display) -> io::Result<()> {
        use std::fmt::Write as _;
        self.text.clear();
        // writing into a String does not fail
        let _ = write!(self.text, "{value}");
        Ok(self.writer.write_field(&self.text)?)
    }

    /// `cell`, left empty for `None`.
    fn opt(&mut self, value: Option<impl std::fmt::Display>) -> io::Result<()> {
        match value {
            Some(v) => self.cell(v),
            None => Ok(self.writer.write_field("")?),
        }
    }

    /// Ends the current row.
    fn end(&mut self) -> io::Result<()> {
        Ok(self.writer.write_record(None::<&[u8]>)?)
    }

    fn into_bytes(self) -> io::Result<Vec<u8>> {
        self.writer
            .into_inner()
            .map_err(|e| io::Error::other(e.to_string()))
    }
}

/// A directory the CSV tables go into, and the files written.
struct CsvDir<'a> {
    dir: &'a std::path::Path,
    written: Vec<std::path::PathBuf>,
}

impl<'a> CsvDir<'a> {
    fn create(dir: &'a std::path::Path) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Self {
            dir,
            written: Vec::new(),
        })
    }
    fn write(&mut self, name: &str, table: Table) -> io::Result<()> {
        let p = self.dir.join(name);
        crate::output::write_staged(&p, &table.into_bytes()?)?;
        self.written.push(p);
        Ok(())
    }
}

/// Writes a run-up's tables into `dir`: `speed.csv`, `orders.csv` (1X with the prediction, 2X),
/// `waterfall.csv` (a row per spectrum, a column per bin), `waterfall_peaks.csv`,
/// `critical_speeds.csv` and `campbell.csv` (the predicted branches).
pub fn write_runup_csv(
    dir: &std::path::Path,
    r: &RunupResults,
) -> io::Result<Vec<std::path::PathBuf>> {
    let mut out = CsvDir::create(dir)?;
    let mut t = Table::new(&["time_s", "speed_rpm", "source", "std_rpm"])?;
    for e in &r.speed.trace {
        t.cell(e.time_s)?;
        t.cell(e.speed_rpm)?;
        t.cell(match e.source {
            crate::dsp::tacho::SpeedSource::Tacho => "tacho",
            crate::dsp::tacho::SpeedSource::Vibration => "vibration",
        })?;
        t.opt(e.std_rpm)?;
        t.end()?;
    }
    out.write("speed.csv", t)?;
    let mut t = Table::new(&[
        "order",
        "time_s",
        "speed_rpm",
        "amplitude",
        "phase_deg",
        "predicted_amplitude",
    ])?;
    for (i, p) in r.order_1x.iter().enumerate() {
        t.cell(1)?;
        t.cell(p.time_s)?;
        t.cell(p.speed_rpm)?;
        t.cell(p.amplitude)?;
        t.opt(p.phase_deg.is_finite().then_some(p.phase_deg))?;
        t.opt(r.predicted_1x.get(i))?;
        t.end()?;
    }
    for p in &r.order_2x {
        for v in [2.0, p.time_s, p.speed_rpm, p.amplitude, p.phase_deg] {
            t.cell(v)?;
        }
        t.opt(None::<f64>)?;
        t.end()?;
    }
    out.write("orders.csv", t)?;
    let bins: Vec<String> = r.waterfall.first().map_or(Vec::new(), |w| {
        (0..w.amplitude.len())
            .map(|k| format!("{}_hz", k as f64 * w.freq_step_hz))
            .collect()
    });
    let header: Vec<&str> = ["time_s", "speed_rpm"]
        .into_iter()
        .chain(bins.iter().map(String::as_str))
        .collect();
    let mut t = Table::new(&header)?;
    for w in &r.waterfall {
        t.cell(w.time_s)?;
        t.cell(w.speed_rpm)?;
        for a in &w.amplitude {
            t.cell(a)?;
        }
        t.end()?;
    }
    out.write("waterfall.csv", t)?;
    let mut t = Table::new(&["speed_rpm", "freq_hz"])?;
    for (v, f) in &r.waterfall_peaks {
        t.cell(v)?;
        t.cell(f)?;
        t.end()?;
    }
    out.write("waterfall_peaks.csv", t)?;
    let mut t = Table::new(&[
        "sweep",
        "predicted_rpm",
        "campbell_rpm",
        "measured_rpm",
        "error_pct",
        "amplification_factor",
        "phase_shift_deg",
        "tolerance_pct",
        "passed",
    ])?;
    for c in &r.critical_speeds {
        let m = c.measured.as_ref();
        t.cell(c.sweep)?;
        t.cell(c.predicted_rpm)?;
        t.opt(c.campbell_rpm)?;
        t.opt(m.map(|m| m.speed_rpm))?;
        t.opt(c.error_pct)?;
        t.opt(m.and_then(|m| m.amplification_factor))?;
        t.opt(m.and_then(|m| m.phase_shift_deg))?;
        t.cell(c.tolerance_pct)?;
        t.cell(c.passed)?;
        t.end()?;
    }
    out.write("critical_speeds.csv", t)?;
    let c = &r.campbell;
    let names: Vec<String> = c
        .branches
        .iter()
        .enumerate()
        .map(|(i, b)| format!("{}_{:?}_{i}_hz", b.mode.replace(' ', "_"), b.whirl))
        .collect();
    let header: Vec<&str> = std::iter::once("speed_rpm")
        .chain(names.iter().map(String::as_str))
        .collect();
    let mut t = Table::new(&header)?;
    for (k, v) in c.speeds_rpm.iter().enumerate() {
        t.cell(v)?;
        for b in &c.branches {
            t.opt(b.freq_hz.get(k))?;
        }
        t.end()?;
    }
    out.write("campbell.csv", t)?;
    Ok(out.written)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_value_holding_a_comma_and_a_quote_is_quoted_as_rfc_4180_says() {
        let mut t = super::Table::new(&["index", "reason", "value"]).unwrap();
        t.cell(1).unwrap();
        t.cell("clipped, \"hard\" at 440 N").unwrap();
        t.opt(Some(0.1 + 0.2)).unwrap();
        t.end().unwrap();
        t.cell(2).unwrap();
        t.cell("").unwrap();
        t.opt(None::<f64>).unwrap();
        t.end().unwrap();
        let text = String::from_utf8(t.into_bytes().unwrap()).unwrap();
        println!("{text}");
        assert_eq!(
            text,
            "index,reason,value\n1,\"clipped, \"\"hard\"\" at 440 N\",0.30000000000000004\n2,,\n"
        );
    }

    #[test]
    fn fortran_exponents() {
        assert_eq!(super::e13(6.25), "  6.25000e+00");
        assert_eq!(super::e20(-1.5e-7), "  -1.50000000000e-07");
    }
}
