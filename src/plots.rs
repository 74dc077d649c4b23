//! Plots of a session's results, SVG and PNG (plotters, with the DejaVu font bundled so that
//! no system font library is needed): for a hammer test, the FRF magnitude and phase with the
//! model's prediction overlaid, the coherence below, and the rejected hits listed.

use crate::analysis::HammerResults;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
#[error("{file}: cannot draw the plot: {message}")]
pub struct PlotError {
    file: PathBuf,
    message: String,
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // the bundled font is valid; a failure would only leave text out of the plots
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &HammerResults,
    title: &str,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let Some(f) = &r.frf else {
        return Err("no accepted hit, so no FRF".into());
    };
    let (top, rest) = root.split_vertically(root.dim_in_pixel().1 * 45 / 100);
    let (mid, rest) = rest.split_vertically(rest.dim_in_pixel().1 * 45 / 100);
    let (bottom, notes) = rest.split_vertically(rest.dim_in_pixel().1 * 75 / 100);
    let x_max = f.freq_hz.last().copied().unwrap_or(1.0);
    let db = |re: f64, im: f64| 20.0 * (re.hypot(im).max(1e-12)).log10();
    let meas: Vec<(f64, f64)> = f
        .freq_hz
        .iter()
        .zip(f.h1_re.iter().zip(&f.h1_im))
        .skip(1)
        .map(|(&x, (&a, &b))| (x, db(a, b)))
        .collect();
    let pred: Vec<(f64, f64)> = f
        .freq_hz
        .iter()
        .zip(f.predicted_re.iter().zip(&f.predicted_im))
        .skip(1)
        .map(|(&x, (&a, &b))| (x, db(a, b)))
        .collect();
    let (lo, hi) = meas
        .iter()
        .chain(&pred)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            (l.min(p.1), h.max(p.1))
        });
    let mut c = ChartBuilder::on(&top)
        .caption(title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(24)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x_max, (lo - 5.0)..(hi + 5.0))
        .map_err(e)?;
    c.configure_mesh()
        .y_desc("|H1| dB re 1 m/s^2/N")
        .draw()
        .map_err(e)?;
    c.draw_series(LineSeries::new(meas, &BLUE))
        .map_err(e)?
        .label(format!("measured H1 ({} hits)", f.hits_averaged))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE));
    c.draw_series(LineSeries::new(pred, &RED))
        .map_err(e)?
        .label("embedded model")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED));
    c.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    let phase = |re: &[f64], im: &[f64]| -> Vec<(f64, f64)> {
        f.freq_hz
            .iter()
            .zip(re.iter().zip(im))
            .skip(1)
            .map(|(&x, (&a, &b))| (x, b.atan2(a).to_degrees()))
            .collect()
    };
    let mut c = ChartBuilder::on(&mid)
        .margin(8)
        .x_label_area_size(24)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x_max, -180.0..180.0)
        .map_err(e)?;
    c.configure_mesh().y_desc("phase, deg").draw().map_err(e)?;
    c.draw_series(LineSeries::new(phase(&f.h1_re, &f.h1_im), &BLUE))
        .map_err(e)?;
    c.draw_series(LineSeries::new(
        phase(&f.predicted_re, &f.predicted_im),
        &RED,
    ))
    .map_err(e)?;
    let mut c = ChartBuilder::on(&bottom)
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x_max, 0.0..1.05)
        .map_err(e)?;
    c.configure_mesh()
        .x_desc("frequency, Hz")
        .y_desc("coherence")
        .draw()
        .map_err(e)?;
    c.draw_series(LineSeries::new(
        f.freq_hz.iter().copied().zip(f.coherence.iter().copied()),
        &BLUE,
    ))
    .map_err(e)?;
    c.draw_series(LineSeries::new(
        vec![(0.0, 0.75), (x_max, 0.75)],
        &BLACK.mix(0.5),
    ))
    .map_err(e)?;
    let rejected: Vec<String> = r
        .hits
        .iter()
        .filter(|h| !h.accepted)
        .map(|h| {
            format!(
                "hit {} at {:.2} s: {}",
                h.index,
                h.time_s,
                h.reason.clone().unwrap_or_default()
            )
        })
        .collect();
    let mut lines = vec![format!(
        "{} hits, {} accepted. Rejected: {}",
        r.hits.len(),
        r.hits.iter().filter(|h| h.accepted).count(),
        if rejected.is_empty() {
            "none".to_string()
        } else {
            String::new()
        }
    )];
    lines.extend(rejected);
    for (i, l) in lines.iter().take(8).enumerate() {
        notes
            .draw_text(
                l,
                &("sans-serif", 13).into_font().color(&BLACK),
                (12, 4 + 15 * i as i32),
            )
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Writes `frf.svg` and `frf.png` into `dir`.
pub fn hammer_plots(dir: &Path, r: &HammerResults, title: &str) -> Result<Vec<PathBuf>, PlotError> {
    register_font();
    let err = |file: &Path, message: String| PlotError {
        file: file.to_path_buf(),
        message,
    };
    std::fs::create_dir_all(dir).map_err(|e| err(dir, e.to_string()))?;
    let (svg, png) = (dir.join("frf.svg"), dir.join("frf.png"));
    {
        let root = SVGBackend::new(&svg, (1000, 900)).into_drawing_area();
        draw(&root, r, title).map_err(|m| err(&svg, m))?;
    }
    {
        let root = BitMapBackend::new(&png, (1000, 900)).into_drawing_area();
        draw(&root, r, title).map_err(|m| err(&png, m))?;
    }
    Ok(vec![svg, png])
}
