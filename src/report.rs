//! Human-readable renderings of results: the tables `spinrig predict` prints.

use crate::predict::{Prediction, Rotordynamics};
use std::fmt::Write;

/// Tables of a prediction, for people at a terminal.
pub fn predict_table(p: &Prediction) -> String {
    let mut s = String::new();
    // writing to a String cannot fail
    let _ = write_prediction(&mut s, p);
    s
}

fn write_rotordynamics(s: &mut String, p: &Rotordynamics) -> std::fmt::Result {
    writeln!(s, "max operating speed   {:.1} krpm", p.max_speed_rpm / 1e3)?;
    {
        let crit = &p.critical_speeds;
        writeln!(s, "\ncritical speeds (1X crossings)")?;
        writeln!(
            s,
            "  {:>10}  {:<9} {:<14} {:>8}  stable",
            "krpm", "whirl", "mode", "zeta"
        )?;
        for c in crit {
            writeln!(
                s,
                "  {:>10.2}  {:<9} {:<14} {:>8.4}  {}",
                c.rpm / 1e3,
                c.whirl.to_string(),
                c.mode,
                c.damping_ratio,
                if c.stable { "yes" } else { "NO" }
            )?;
        }
        match (p.first_flexural_critical_rpm, p.separation_margin_pct) {
            (Some(f), Some(m)) => writeln!(
                s,
                "first flexural critical {:.1} krpm, separation margin {m:.1} %",
                f / 1e3
            )?,
            _ => writeln!(s, "first flexural critical: none in the Campbell sweep")?,
        }
    }
    writeln!(
        s,
        "stable over the sweep: {}",
        if p.stable { "yes" } else { "NO" }
    )?;
    if let Some(u) = &p.unbalance {
        writeln!(
            s,
            "\nunbalance response, G {} mm/s (e = {:.3} um, U = {:.3e} kg m over {} planes), 0 to {:.0} krpm",
            u.balance_grade_mm_s,
            u.eccentricity_um,
            u.total_unbalance_kg_m,
            u.planes_mm.len(),
            u.max_rpm / 1e3
        )?;
        for c in &u.cases {
            writeln!(
                s,
                "  {:<7} peak {:.2} um at {:.1} krpm, {:.1} mm",
                format!("{:?}", c.arrangement).to_lowercase(),
                c.peak_um,
                c.at_rpm / 1e3,
                c.at_mm
            )?;
        }
    }
    {
        let c = &p.campbell;
        writeln!(
            s,
            "\nCampbell branches at 0 / {:.0} krpm",
            c.speeds_rpm.last().copied().unwrap_or(0.0) / 1e3
        )?;
        for b in &c.branches {
            let (f0, f1) = (
                b.freq_hz.first().copied().unwrap_or(0.0),
                b.freq_hz.last().copied().unwrap_or(0.0),
            );
            writeln!(
                s,
                "  {:<9} {:<14} {:>9.1} Hz -> {:>9.1} Hz",
                b.whirl.to_string(),
                b.mode,
                f0,
                f1
            )?;
        }
    }
    {
        let r = &p.reduced_model;
        writeln!(
            s,
            "\nreduced model: {} of {} DOFs ({} standstill modes), {} of {} states",
            r.reduced_dofs, r.full_dofs, r.kept_standstill_modes, r.reduced_states, r.full_states
        )?;
    }
    Ok(())
}

fn write_prediction(s: &mut String, p: &Prediction) -> std::fmt::Result {
    writeln!(
        s,
        "rig {}  ({})",
        p.rig,
        if p.supported {
            "supported"
        } else {
            "free-free"
        }
    )?;
    writeln!(s, "rotor mass            {:.1} g", p.rotor_mass_kg * 1e3)?;
    let ff: Vec<String> = p.free_free_hz.iter().map(|f| format!("{f:.0}")).collect();
    writeln!(
        s,
        "free-free bending     {} Hz",
        if ff.is_empty() {
            "none in band".into()
        } else {
            ff.join(", ")
        }
    )?;
    if let Some(b) = &p.burst {
        write!(
            s,
            "burst speed           {:.1} krpm (strength {:.0} MPa / {:.2})",
            b.burst_speed_rpm / 1e3,
            b.tensile_strength_mpa,
            b.safety_factor
        )?;
        match b.stress_at_max_speed_mpa {
            Some(m) => writeln!(s, ", {m:.0} MPa at the maximum speed")?,
            None => writeln!(s)?,
        }
    }
    if let Some(r) = &p.rotordynamics {
        write_rotordynamics(s, r)?;
    }
    if let Some(fits) = &p.support_fit {
        writeln!(
            s,
            "\nO-ring identification (per O-ring, data-driven model over 1.5-3.75 kHz)"
        )?;
        for f in fits {
            writeln!(
                s,
                "  support {} (squeeze {:.2} %)",
                f.support, f.squeeze_pct
            )?;
            for (label, mw, e) in [
                ("configured", &f.configured, &f.configured_error),
                ("fitted", &f.fitted, &f.fitted_error),
            ] {
                if let Some(m) = mw {
                    writeln!(
                        s,
                        "    {label:<10} k1 {:.3e} c1 {:.2} k2 {:.3e} c2 {:.1}   rms error k' {:.2} % k'' {:.2} %",
                        m.k1_n_m, m.c1_ns_m, m.k2_n_m, m.c2_ns_m, e.storage_rms_pct, e.loss_rms_pct
                    )?;
                }
            }
        }
    }
    Ok(())
}
