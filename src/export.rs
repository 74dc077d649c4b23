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
    let mut file = |name: &str, text: String| out.write(name, text);
    let mut s = String::from("index,time_s,peak_force_n,accepted,reason,coherence_with\n");
    for h in &r.hits {
        s += &format!(
            "{},{},{},{},\"{}\",{}\n",
            h.index,
            h.time_s,
            h.peak_force_n,
            h.accepted,
            h.reason.clone().unwrap_or_default().replace('"', "'"),
            h.coherence_with.map_or(String::new(), |c| c.to_string())
        );
    }
    file("hits.csv", s)?;
    if let Some(f) = &r.frf {
        // accelerance, m/s^2 per N: the unit is in every column name
        let mut s = String::from(
            "freq_hz,h1_re_m_s2_per_n,h1_im_m_s2_per_n,h2_re_m_s2_per_n,h2_im_m_s2_per_n,\
             hv_re_m_s2_per_n,hv_im_m_s2_per_n,coherence,predicted_re_m_s2_per_n,\
             predicted_im_m_s2_per_n\n",
        );
        for k in 0..f.freq_hz.len() {
            s += &format!(
                "{},{},{},{},{},{},{},{},{},{}\n",
                f.freq_hz[k],
                f.h1_re[k],
                f.h1_im[k],
                f.h2_re[k],
                f.h2_im[k],
                f.hv_re[k],
                f.hv_im[k],
                f.coherence[k],
                f.predicted_re[k],
                f.predicted_im[k]
            );
        }
        file("frf.csv", s)?;
    }
    let mut s = String::from("freq_hz,damping_ratio,freq_std_hz,damping_ratio_std\n");
    for m in &r.modes {
        s += &format!(
            "{},{},{},{}\n",
            m.freq_hz, m.damping_ratio, m.freq_std_hz, m.damping_ratio_std
        );
    }
    file("modes.csv", s)?;
    let mut s = String::from("mode,measured_hz,predicted_hz,error_pct\n");
    for c in &r.comparison {
        let opt = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
        s += &format!(
            "{},{},{},{}\n",
            c.mode,
            opt(c.measured_hz),
            c.predicted_hz,
            opt(c.error_pct)
        );
    }
    file("comparison.csv", s)?;
    Ok(out.written)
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
    fn write(&mut self, name: &str, text: String) -> io::Result<()> {
        let p = self.dir.join(name);
        crate::output::write_staged(&p, text.as_bytes())?;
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
    use std::fmt::Write as _;
    let mut out = CsvDir::create(dir)?;
    let mut file = |name: &str, text: String| out.write(name, text);
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    let mut s = String::from("time_s,speed_rpm,source,std_rpm\n");
    for e in &r.speed.trace {
        let source = match e.source {
            crate::dsp::tacho::SpeedSource::Tacho => "tacho",
            crate::dsp::tacho::SpeedSource::Vibration => "vibration",
        };
        let _ = writeln!(
            s,
            "{},{},{source},{}",
            e.time_s,
            e.speed_rpm,
            opt(e.std_rpm)
        );
    }
    file("speed.csv", s)?;
    let unit = "amplitude";
    let mut s = format!("order,time_s,speed_rpm,{unit},phase_deg,predicted_{unit}\n");
    for (i, p) in r.order_1x.iter().enumerate() {
        let phase = if p.phase_deg.is_finite() {
            p.phase_deg.to_string()
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "1,{},{},{},{phase},{}",
            p.time_s,
            p.speed_rpm,
            p.amplitude,
            opt(r.predicted_1x.get(i).copied())
        );
    }
    for p in &r.order_2x {
        let _ = writeln!(
            s,
            "2,{},{},{},{},",
            p.time_s, p.speed_rpm, p.amplitude, p.phase_deg
        );
    }
    file("orders.csv", s)?;
    let mut s = String::from("time_s,speed_rpm");
    if let Some(w) = r.waterfall.first() {
        for k in 0..w.amplitude.len() {
            let _ = write!(s, ",{}_hz", k as f64 * w.freq_step_hz);
        }
    }
    s.push('\n');
    for w in &r.waterfall {
        let _ = write!(s, "{},{}", w.time_s, w.speed_rpm);
        for a in &w.amplitude {
            let _ = write!(s, ",{a}");
        }
        s.push('\n');
    }
    file("waterfall.csv", s)?;
    let mut s = String::from("speed_rpm,freq_hz\n");
    for (v, f) in &r.waterfall_peaks {
        let _ = writeln!(s, "{v},{f}");
    }
    file("waterfall_peaks.csv", s)?;
    let mut s = String::from(
        "sweep,predicted_rpm,campbell_rpm,measured_rpm,error_pct,amplification_factor,\
         phase_shift_deg,tolerance_pct,passed\n",
    );
    for c in &r.critical_speeds {
        let m = c.measured.as_ref();
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{}",
            c.sweep,
            c.predicted_rpm,
            opt(c.campbell_rpm),
            opt(m.map(|m| m.speed_rpm)),
            opt(c.error_pct),
            opt(m.and_then(|m| m.amplification_factor)),
            opt(m.and_then(|m| m.phase_shift_deg)),
            c.tolerance_pct,
            c.passed
        );
    }
    file("critical_speeds.csv", s)?;
    let c = &r.campbell;
    let mut s = String::from("speed_rpm");
    for (i, b) in c.branches.iter().enumerate() {
        let _ = write!(s, ",{}_{:?}_{i}_hz", b.mode.replace(' ', "_"), b.whirl);
    }
    s.push('\n');
    for (k, v) in c.speeds_rpm.iter().enumerate() {
        let _ = write!(s, "{v}");
        for b in &c.branches {
            let _ = write!(s, ",{}", opt(b.freq_hz.get(k).copied()));
        }
        s.push('\n');
    }
    file("campbell.csv", s)?;
    Ok(out.written)
}

#[cfg(test)]
mod tests {
    #[test]
    fn fortran_exponents() {
        assert_eq!(super::e13(6.25), "  6.25000e+00");
        assert_eq!(super::e20(-1.5e-7), "  -1.50000000000e-07");
    }
}
