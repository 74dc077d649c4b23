//! Critical speeds from a 1X order cut (one sweep direction): a peak of the amplitude together
//! with a phase shift across it, and the amplification factor by the half-power method
//! (API 684: `AF = N_c / (N_2 - N_1)`, `N_1`, `N_2` the speeds where the amplitude is the peak's
//! `1/sqrt 2`). A peak without the phase shift is a local bump, not a critical.
//!
//! The cut is first smoothed (complex mean over `smooth` points either side, so noise does not
//! make peaks); a peak must be the largest amplitude within `isolation_share` of its speed, and
//! the amplitude must fall to half power below it, and it must stand `min_snr` times above the
//! scatter of the raw points about the smoothed cut (noise makes bumps at low speed, where the
//! 1X is small). Its speed is the maximum of a least-squares cubic through the raw points
//! above `vertex_share` of the peak, so that the noise of single points averages out on a flat
//! top (a cubic, because a parabola's vertex leans with a heavily damped, skewed peak). When the sweep ends before the amplitude
//! falls to half power above the peak, the factor comes from the lower side alone
//! (`N_c / (2 (N_c - N_1))`) and says so.

use crate::fem::eigen::C64;

#[derive(Clone, Debug, PartialEq)]
pub struct CriticalSettings {
    pub smooth: usize,
    pub isolation_share: f64,
    /// Least phase change between the half-power points, degrees.
    pub min_phase_shift_deg: f64,
    /// Least ratio of the peak to the scatter of the points about the smoothed cut.
    pub min_snr: f64,
    /// The peak's speed is the maximum of a cubic fitted to the points above this share of it.
    pub vertex_share: f64,
    /// The cut has a phase (a tacho reference); without one a peak is judged on its amplitude
    /// alone and says so (`phase_checked: false`).
    pub phase_known: bool,
}

impl Default for CriticalSettings {
    fn default() -> Self {
        Self {
            smooth: 2,
            isolation_share: 0.1,
            min_phase_shift_deg: 30.0,
            min_snr: 10.0,
            vertex_share: 0.8,
            phase_known: true,
        }
    }
}

/// A peak of the 1X cut, critical or not.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MeasuredPeak {
    pub speed_rpm: f64,
    pub amplitude: f64,
    /// Half-power speeds below and above (the upper one is missing when the sweep ends first).
    pub half_power_rpm: [Option<f64>; 2],
    pub amplification_factor: Option<f64>,
    /// `"both sides"` or `"lower side only"`.
    pub half_power_method: &'static str,
    /// Phase change from the lower to the upper half-power point (or the same distance above
    /// the peak), degrees; negative is a lag growing with speed.
    pub phase_shift_deg: Option<f64>,
    /// A peak with the phase shift: a critical speed.
    pub critical: bool,
    /// False when the cut had no phase (no tacho): the peak was not checked for a phase shift.
    pub phase_checked: bool,
}

/// Peaks of a cut given as `(speed_rpm, complex amplitude)` points of one sweep direction.
pub fn find_peaks(points: &[(f64, C64)], s: &CriticalSettings) -> Vec<MeasuredPeak> {
    let mut pts: Vec<(f64, C64)> = points.iter().copied().filter(|p| p.0 > 0.0).collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = pts.len();
    if n < 2 * s.smooth + 3 {
        return Vec::new();
    }
    let smoothed: Vec<(f64, C64)> = (0..n)
        .map(|i| {
            let lo = i.saturating_sub(s.smooth);
            let hi = (i + s.smooth + 1).min(n);
            let c: C64 = pts[lo..hi].iter().map(|p| p.1).sum::<C64>() / (hi - lo) as f64;
            (pts[i].0, c)
        })
        .collect();
    let amp: Vec<f64> = smoothed.iter().map(|p| p.1.norm()).collect();
    let raw_amp: Vec<f64> = pts.iter().map(|p| p.1.norm()).collect();
    let speed: Vec<f64> = smoothed.iter().map(|p| p.0).collect();
    // phase unwrapped along the sweep
    let mut phase = Vec::with_capacity(n);
    for (i, p) in smoothed.iter().enumerate() {
        let a = p.1.arg();
        phase.push(match i {
            0 => a,
            _ => {
                let prev: f64 = phase[i - 1];
                prev + (a - prev + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                    - std::f64::consts::PI
            }
        });
    }
    let interp = |x: f64, xs: &[f64], ys: &[f64]| -> f64 {
        let j = xs.partition_point(|&v| v < x).clamp(1, xs.len() - 1);
        let (x0, x1) = (xs[j - 1], xs[j]);
        let g = if x1 > x0 {
            ((x - x0) / (x1 - x0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        ys[j - 1] + g * (ys[j] - ys[j - 1])
    };
    let mut peaks = Vec::new();
    for i in 1..n - 1 {
        if !(amp[i] > amp[i - 1] && amp[i] >= amp[i + 1]) {
            continue;
        }
        let isolated = (0..n).all(|j| {
            (speed[j] - speed[i]).abs() > s.isolation_share * speed[i] || amp[j] <= amp[i]
        });
        if !isolated {
            continue;
        }
        // scatter of the raw points about the smoothed cut, within the isolation window
        let (mut sum, mut count) = (0.0, 0usize);
        for j in 0..n {
            if (speed[j] - speed[i]).abs() <= s.isolation_share * speed[i] {
                sum += (pts[j].1 - smoothed[j].1).norm_sqr();
                count += 1;
            }
        }
        let scatter = (sum / count.max(1) as f64).sqrt();
        if amp[i] < s.min_snr * scatter {
            continue;
        }
        let half = amp[i] / std::f64::consts::SQRT_2;
        // walk down to half power on either side, stopping at a higher point
        let crossing = |range: &mut dyn Iterator<Item = usize>| -> Option<f64> {
            let mut prev = i;
            for j in range {
                if amp[j] > amp[i] {
                    return None;
                }
                if amp[j] <= half {
                    let g = (amp[prev] - half) / (amp[prev] - amp[j]);
                    return Some(speed[prev] + g * (speed[j] - speed[prev]));
                }
                prev = j;
            }
            None
        };
        let Some(lower) = crossing(&mut (0..i).rev()) else {
            continue;
        };
        let upper = crossing(&mut (i + 1..n));
        // the peak's speed: vertex of a parabola through the raw points of the top
        let mut lo = i;
        while lo > 0 && amp[lo - 1] >= s.vertex_share * amp[i] {
            lo -= 1;
        }
        let mut hi = i;
        while hi + 1 < n && amp[hi + 1] >= s.vertex_share * amp[i] {
            hi += 1;
        }
        let (lo, hi) = (lo.min(i - 1), hi.max(i + 1));
        let peak_rpm = cubic_peak(&speed[lo..=hi], &raw_amp[lo..=hi])
            .filter(|v| (speed[lo]..=speed[hi]).contains(v))
            .unwrap_or(speed[i]);
        let (af, method) = match upper {
            Some(u) if u > lower => (Some(peak_rpm / (u - lower)), "both sides"),
            _ if peak_rpm > lower => (
                Some(peak_rpm / (2.0 * (peak_rpm - lower))),
                "lower side only",
            ),
            _ => (None, "lower side only"),
        };
        let top = upper.unwrap_or(peak_rpm + (peak_rpm - lower));
        let phase_shift = (s.phase_known && top <= speed[n - 1])
            .then(|| (interp(top, &speed, &phase) - interp(lower, &speed, &phase)).to_degrees());
        let critical = if s.phase_known {
            phase_shift.is_some_and(|d| d.abs() >= s.min_phase_shift_deg)
        } else {
            true
        };
        peaks.push(MeasuredPeak {
            speed_rpm: peak_rpm,
            amplitude: amp[i],
            half_power_rpm: [Some(lower), upper],
            amplification_factor: af,
            half_power_method: method,
            phase_shift_deg: phase_shift,
            critical,
            phase_checked: s.phase_known,
        });
    }
    peaks
}

/// Speed of the maximum of the least-squares cubic through `(x, y)` inside `[x0, xn]` (a cubic
/// follows the lean of a heavily damped peak, which biases a parabola's vertex); None unless
/// the maximum lies inside.
fn cubic_peak(x: &[f64], y: &[f64]) -> Option<f64> {
    let xm = x.iter().sum::<f64>() / x.len() as f64;
    let scale = x
        .iter()
        .map(|v| (v - xm).abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let mut m = nalgebra::Matrix4::<f64>::zeros();
    let mut r = nalgebra::Vector4::<f64>::zeros();
    for (&xi, &yi) in x.iter().zip(y) {
        let u = (xi - xm) / scale;
        let row = nalgebra::Vector4::new(1.0, u, u * u, u * u * u);
        m += row * row.transpose();
        r += row * yi;
    }
    let p = m.try_inverse()? * r;
    let value = |u: f64| p[0] + u * (p[1] + u * (p[2] + u * p[3]));
    // stationary points: p1 + 2 p2 u + 3 p3 u^2 = 0
    let (a, b, c) = (3.0 * p[3], 2.0 * p[2], p[1]);
    let roots: Vec<f64> = if a.abs() < 1e-12 * b.abs().max(1e-300) {
        if b == 0.0 { vec![] } else { vec![-c / b] }
    } else {
        let d = b * b - 4.0 * a * c;
        if d < 0.0 {
            vec![]
        } else {
            vec![(-b + d.sqrt()) / (2.0 * a), (-b - d.sqrt()) / (2.0 * a)]
        }
    };
    let (u0, u1) = ((x[0] - xm) / scale, (x[x.len() - 1] - xm) / scale);
    roots
        .into_iter()
        .filter(|&u| u > u0 && u < u1 && b + 2.0 * a * u < 0.0)
        .max_by(|&p, &q| value(p).total_cmp(&value(q)))
        .map(|u| xm + u * scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A single-degree-of-freedom unbalance response `r^2 / (1 - r^2 + 2 j zeta r)`: peak near
    /// `1 / sqrt(1 - 2 zeta^2)`, amplification about `1 / (2 zeta)`, a phase lag through 90
    /// degrees.
    #[test]
    fn sdof_unbalance_response() {
        let (nc, zeta) = (30_000.0, 0.05);
        let pts: Vec<(f64, C64)> = (1..=600)
            .map(|i| {
                let n = 100.0 * i as f64;
                let r = n / nc;
                (
                    n,
                    C64::new(r * r, 0.0) / C64::new(1.0 - r * r, 2.0 * zeta * r),
                )
            })
            .collect();
        let peaks = find_peaks(
            &pts,
            &CriticalSettings {
                smooth: 0,
                ..Default::default()
            },
        );
        assert_eq!(peaks.len(), 1, "{peaks:?}");
        let p = &peaks[0];
        let expected = nc / (1.0 - 2.0 * zeta * zeta).sqrt();
        assert!((p.speed_rpm - expected).abs() < 20.0, "{p:?}");
        let af = p.amplification_factor.unwrap_or(0.0);
        assert!((af - 1.0 / (2.0 * zeta)).abs() < 0.05 * af, "{p:?}");
        assert!(
            p.critical && p.phase_shift_deg.unwrap_or(0.0) < -80.0,
            "{p:?}"
        );
    }

    #[test]
    fn a_bump_without_phase_shift_is_no_critical() {
        let pts: Vec<(f64, C64)> = (1..=400)
            .map(|i| {
                let n = 100.0 * i as f64;
                let bump = 1.0 + 2.0 * (-((n - 20_000.0) / 2000.0).powi(2)).exp();
                (n, C64::from_polar(bump, 0.3))
            })
            .collect();
        let peaks = find_peaks(&pts, &CriticalSettings::default());
        assert_eq!(peaks.len(), 1);
        assert!(!peaks[0].critical, "{:?}", peaks[0]);
    }
}
