//! Exports of a session's results for other tools: UFF 58 (the FRF and its coherence, as modal
//! software and pyuff read them) and CSV tables.

use crate::analysis::{FrfReport, HammerResults};
use std::io::{self, Write};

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
    std::fs::create_dir_all(dir)?;
    let mut written = Vec::new();
    let mut file = |name: &str, text: String| -> io::Result<()> {
        let p = dir.join(name);
        std::fs::write(&p, text)?;
        written.push(p);
        Ok(())
    };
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
    Ok(written)
}

/// `YYYY-MM-DD HH:MM:SS UTC` of a time in ns since the Unix epoch (civil calendar).
pub fn utc_date(t_ns: u64) -> String {
    let secs = t_ns / 1_000_000_000;
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // days to civil date (H. Hinnant's algorithm)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn dates_and_fortran_exponents() {
        assert_eq!(
            super::utc_date(1_767_225_600_000_000_000),
            "2026-01-01 00:00:00 UTC"
        );
        assert_eq!(
            super::utc_date(951_782_400_000_000_000),
            "2000-02-29 00:00:00 UTC"
        );
        assert_eq!(super::e13(6.25), "  6.25000e+00");
        assert_eq!(super::e20(-1.5e-7), "  -1.50000000000e-07");
    }
}
