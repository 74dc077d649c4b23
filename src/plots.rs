//! Plots of a session's results, SVG and PNG (plotters, with the DejaVu font bundled so that
//! no system font library is needed): for a hammer test, the FRF magnitude and phase with the
//! model's prediction overlaid, the coherence below, and the rejected hits listed; for a
//! run-up, the waterfall colour map with the predicted Campbell branches and the shaft orders
//! over it, the Campbell diagram with the measured points (resonance humps of the waterfall,
//! measured critical speeds), and the Bode plot of the 1X cut with the predicted unbalance
//! response.

use crate::analysis::{HammerResults, RunupResults};
use crate::output::StagedDir;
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
    let mut staged = StagedDir::new(dir).map_err(|e| err(dir, e.to_string()))?;
    let (svg, png) = (staged.path("frf.svg"), staged.path("frf.png"));
    {
        let root = SVGBackend::new(&svg, (1000, 900)).into_drawing_area();
        draw(&root, r, title).map_err(|m| err(&svg, m))?;
    }
    {
        let root = BitMapBackend::new(&png, (1000, 900)).into_drawing_area();
        draw(&root, r, title).map_err(|m| err(&png, m))?;
    }
    staged.commit().map_err(|e| err(dir, e.to_string()))
}

/// Writes `waterfall.png`, `campbell.svg`/`.png` and `bode.svg`/`.png` into `dir`.
pub fn runup_plots(dir: &Path, r: &RunupResults, title: &str) -> Result<Vec<PathBuf>, PlotError> {
    register_font();
    let err = |file: &Path, message: String| PlotError {
        file: file.to_path_buf(),
        message,
    };
    let mut staged = StagedDir::new(dir).map_err(|e| err(dir, e.to_string()))?;
    let png = staged.path("waterfall.png");
    {
        let root = BitMapBackend::new(&png, (1100, 800)).into_drawing_area();
        draw_waterfall(&root, r, title).map_err(|m| err(&png, m))?;
    }
    const SIZE: (u32, u32) = (1000, 750);
    for name in ["campbell", "bode"] {
        let (svg, png) = (
            staged.path(&format!("{name}.svg")),
            staged.path(&format!("{name}.png")),
        );
        let svg_root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        let png_root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        let (a, b) = match name {
            "campbell" => (campbell(&svg_root, r, title), campbell(&png_root, r, title)),
            _ => (bode(&svg_root, r, title), bode(&png_root, r, title)),
        };
        // the backends write their files when dropped
        drop((svg_root, png_root));
        a.map_err(|m| err(&svg, m))?;
        b.map_err(|m| err(&png, m))?;
    }
    staged.commit().map_err(|e| err(dir, e.to_string()))
}

/// The run's speed range, rpm.
fn speed_top(r: &RunupResults) -> f64 {
    (r.speed.max_speed_rpm * 1.05).max(1000.0)
}

/// Predicted forward and backward branches (|frequency|, Hz) up to `top_rpm`.
fn branches(r: &RunupResults, top_rpm: f64) -> Vec<(bool, Vec<(f64, f64)>)> {
    let c = &r.campbell;
    c.branches
        .iter()
        .map(|b| {
            let forward = b.whirl == crate::fem::campbell::Whirl::Forward;
            let pts = c
                .speeds_rpm
                .iter()
                .zip(&b.freq_hz)
                .filter(|(s, _)| **s <= top_rpm)
                .map(|(&s, &f)| (s, f.abs()))
                .collect();
            (forward, pts)
        })
        .collect()
}

fn campbell<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &RunupResults,
    title: &str,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let top = speed_top(r);
    let f_max =
        r.waterfall_freq_step_hz * (r.waterfall.first().map_or(1, |w| w.amplitude.len()) as f64);
    let f_max = if f_max > 0.0 { f_max } else { 10_000.0 };
    let mut c = ChartBuilder::on(root)
        .caption(format!("Campbell diagram: {title}"), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..top, 0.0..f_max)
        .map_err(e)?;
    c.configure_mesh()
        .x_desc("speed, rpm")
        .y_desc("frequency, Hz")
        .draw()
        .map_err(e)?;
    for (i, (forward, pts)) in branches(r, top).into_iter().enumerate() {
        let color = if forward { RED } else { BLUE };
        let s = c
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(e)?;
        if i < 2 {
            s.label(if forward {
                "predicted forward whirl"
            } else {
                "predicted backward whirl"
            })
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
    }
    for k in [1.0, 2.0] {
        c.draw_series(LineSeries::new(
            vec![(0.0, 0.0), (top, k * top / 60.0)],
            BLACK.mix(0.5),
        ))
        .map_err(e)?;
    }
    c.draw_series(
        r.waterfall_peaks
            .iter()
            .map(|&(s, f)| Circle::new((s, f), 3, GREEN.mix(0.8).filled())),
    )
    .map_err(e)?
    .label("measured: resonance humps in the waterfall")
    .legend(|(x, y)| Circle::new((x + 8, y), 3, GREEN.filled()));
    c.draw_series(r.critical_speeds.iter().filter_map(|k| {
        k.measured
            .as_ref()
            .map(|m| Cross::new((m.speed_rpm, m.speed_rpm / 60.0), 8, BLACK.stroke_width(2)))
    }))
    .map_err(e)?
    .label("measured critical speed (1X peak)")
    .legend(|(x, y)| Cross::new((x + 8, y), 5, BLACK.stroke_width(2)));
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

fn bode<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &RunupResults,
    title: &str,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (upper, lower) = root.split_vertically(root.dim_in_pixel().1 * 60 / 100);
    let top = speed_top(r);
    let a_max = r
        .order_1x
        .iter()
        .map(|p| p.amplitude)
        .chain(r.predicted_curve.iter().map(|p| p.1))
        .fold(0.0, f64::max)
        .max(1e-9)
        * 1.1;
    let mut c = ChartBuilder::on(&upper)
        .caption(
            format!("1X of {}: {title}", r.response_channel),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(24)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..top, 0.0..a_max)
        .map_err(e)?;
    c.configure_mesh()
        .y_desc("1X amplitude")
        .draw()
        .map_err(e)?;
    c.draw_series(LineSeries::new(
        r.order_1x.iter().map(|p| (p.speed_rpm, p.amplitude)),
        &BLUE,
    ))
    .map_err(e)?
    .label(format!("measured ({})", r.one_x_source))
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE));
    c.draw_series(LineSeries::new(
        r.predicted_curve.iter().copied(),
        RED.stroke_width(2),
    ))
    .map_err(e)?
    .label("predicted: model response to the fitted unbalance")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED));
    for k in &r.critical_speeds {
        c.draw_series(LineSeries::new(
            vec![(k.predicted_rpm, 0.0), (k.predicted_rpm, a_max)],
            RED.mix(0.4),
        ))
        .map_err(e)?;
        if let Some(m) = &k.measured {
            c.draw_series(LineSeries::new(
                vec![(m.speed_rpm, 0.0), (m.speed_rpm, a_max)],
                BLUE.mix(0.4),
            ))
            .map_err(e)?;
        }
    }
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    let mut c = ChartBuilder::on(&lower)
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..top, -180.0..180.0)
        .map_err(e)?;
    c.configure_mesh()
        .x_desc("speed, rpm")
        .y_desc("1X phase, deg (tacho)")
        .draw()
        .map_err(e)?;
    c.draw_series(
        r.order_1x
            .iter()
            .filter(|p| p.phase_deg.is_finite())
            .map(|p| Circle::new((p.speed_rpm, p.phase_deg), 1, BLUE.filled())),
    )
    .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

fn draw_waterfall<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &RunupResults,
    title: &str,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    // the run-up rows (up to the highest speed), bottom to top
    let t_max = r
        .order_1x
        .iter()
        .max_by(|a, b| a.speed_rpm.total_cmp(&b.speed_rpm))
        .map_or(f64::INFINITY, |p| p.time_s);
    let rows: Vec<_> = r
        .waterfall
        .iter()
        .filter(|w| w.time_s <= t_max + 0.5 && w.speed_rpm.is_finite())
        .collect();
    let Some(first) = rows.first() else {
        return Err("no waterfall rows (no speed estimate during the run)".into());
    };
    let df = first.freq_step_hz;
    let f_max = df * first.amplitude.len() as f64;
    let top = speed_top(r);
    let (lo_db, hi_db) = rows.iter().flat_map(|w| w.amplitude.iter().skip(2)).fold(
        (f64::INFINITY, f64::NEG_INFINITY),
        |(l, h), &a| {
            let d = 20.0 * f64::from(a).max(1e-9).log10();
            (l.min(d), h.max(d))
        },
    );
    let lo_db = lo_db.max(hi_db - 60.0);
    let mut c = ChartBuilder::on(root)
        .caption(
            format!(
                "waterfall of {} (run-up), dB re 1 unit: {title}",
                r.response_channel
            ),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..f_max, 0.0..top)
        .map_err(e)?;
    c.configure_mesh()
        .x_desc("frequency, Hz")
        .y_desc("speed, rpm")
        .disable_mesh()
        .draw()
        .map_err(e)?;
    // each row fills the band halfway to its neighbours
    for (i, w) in rows.iter().enumerate() {
        let below = if i > 0 {
            rows[i - 1].speed_rpm
        } else {
            2.0 * w.speed_rpm - rows.get(1).map_or(w.speed_rpm + 1000.0, |n| n.speed_rpm)
        };
        let above = rows
            .get(i + 1)
            .map_or(2.0 * w.speed_rpm - below, |n| n.speed_rpm);
        let (y0, y1) = (0.5 * (below + w.speed_rpm), 0.5 * (w.speed_rpm + above));
        // a cell per bin pair, so the map stays light
        c.draw_series(w.amplitude.chunks(2).enumerate().map(|(k, pair)| {
            let a = pair.iter().fold(0.0f32, |m, &x| m.max(x));
            let d = 20.0 * f64::from(a).max(1e-9).log10();
            let g = ((d - lo_db) / (hi_db - lo_db)).clamp(0.0, 1.0);
            let color = ViridisRGB::get_color(g);
            let f0 = 2.0 * k as f64 * df;
            Rectangle::new([(f0, y0), (f0 + 2.0 * df, y1)], color.filled())
        }))
        .map_err(e)?;
    }
    for (forward, pts) in branches(r, top) {
        let color = if forward { RED } else { WHITE };
        c.draw_series(LineSeries::new(
            pts.into_iter().map(|(s, f)| (f, s)),
            color.stroke_width(2),
        ))
        .map_err(e)?;
    }
    for k in [1.0, 2.0] {
        c.draw_series(LineSeries::new(
            vec![(0.0, 0.0), (k * top / 60.0, top)],
            BLACK.stroke_width(1),
        ))
        .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// `gap.svg` in `dir`: each fitted observable's difference from the model in its standard
/// deviations, against the nominal model and with the verdict's best candidate added.
pub fn gap_plot(dir: &Path, d: &crate::diagnose::Diagnosis) -> Result<PathBuf, PlotError> {
    register_font();
    let err = |message: String| PlotError {
        file: dir.join("gap.svg"),
        message,
    };
    let mut staged = StagedDir::new(dir).map_err(|e| err(e.to_string()))?;
    let file = staged.path("gap.svg");
    let signed = |g: &crate::diagnose::fit::GapEntry| {
        (g.item.measured - g.item.predicted) / g.item.std.max(f64::MIN_POSITIVE)
    };
    let rows: Vec<(String, f64, Option<f64>)> = d
        .gap
        .iter()
        .filter(|g| g.fitted)
        .map(|g| {
            let after = d.after_of(g).map(signed);
            (
                format!("{}: {}", g.session, g.item.observable),
                signed(g),
                after,
            )
        })
        .collect();
    let top = rows
        .iter()
        .flat_map(|r| [r.1.abs(), r.2.map_or(0.0, f64::abs)])
        .fold(3.5, f64::max)
        .min(1e6);
    let height = 120 + 22 * rows.len() as u32;
    {
        let root = SVGBackend::new(&file, (1100, height)).into_drawing_area();
        let draw = || -> Result<(), Box<dyn std::error::Error + '_>> {
            root.fill(&WHITE)?;
            let caption = format!(
                "gap in standard deviations: nominal (grey), with {} (blue)",
                d.verdict.best.as_deref().unwrap_or("no candidate")
            );
            let mut chart = ChartBuilder::on(&root)
                .caption(caption, ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(430)
                .build_cartesian_2d(-top * 1.05..top * 1.05, 0f64..rows.len().max(1) as f64)?;
            let labels: Vec<String> = rows.iter().map(|r| r.0.clone()).collect();
            chart
                .configure_mesh()
                .y_labels(rows.len().max(1))
                .y_label_formatter(&|y| {
                    let i = y.floor() as usize;
                    labels.get(i).cloned().unwrap_or_default()
                })
                .x_desc("(measured - predicted) / sigma")
                .draw()?;
            for (i, (_, before, after)) in rows.iter().enumerate() {
                let y = i as f64;
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(0.0, y + 0.5), (*before, y + 0.9)],
                    RGBColor(150, 150, 150).filled(),
                )))?;
                if let Some(a) = after {
                    chart.draw_series(std::iter::once(Rectangle::new(
                        [(0.0, y + 0.1), (*a, y + 0.5)],
                        BLUE.filled(),
                    )))?;
                }
            }
            for x in [-3.0, 3.0] {
                chart.draw_series(LineSeries::new(
                    [(x, 0.0), (x, rows.len() as f64)],
                    RED.stroke_width(1),
                ))?;
            }
            root.present()?;
            Ok(())
        };
        draw().map_err(|e| err(e.to_string()))?;
    }
    staged.commit().map_err(|e| err(e.to_string()))?;
    Ok(dir.join("gap.svg"))
}
