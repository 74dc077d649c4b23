//! Two-plane balancing of the rotor from run-ups: each plane's unbalance from the 1X cut,
//! by the model (`model_based`) or by measured influence coefficients (`influence`), and the
//! correction mass that cancels it at the plane's correction radius. Pure numerics: the
//! command that reads the runs is `runs`.
//!
//! Angles are on the rotor, from the tacho mark (the angle at which the tacho gives its
//! pulse), in the direction of rotation: a plane unbalance at 37 degrees is corrected by
//! removing mass at 37 degrees or adding it at 217 degrees.

pub mod influence;
pub mod runs;

use crate::config::{BalancingSpec, CorrectionKind};
pub use crate::fem::eigen::C64;

#[derive(Debug, thiserror::Error)]
pub enum BalanceError {
    /// One run cannot serve: the file and why.
    #[error("{file}: {message}")]
    Run { file: String, message: String },
    #[error(transparent)]
    Replay(#[from] crate::replay::ReplayError),
    #[error("{0}")]
    Input(String),
    #[error("{0}")]
    Config(String),
}

/// One plane's unbalance: its value (kg m at its angle) and the standard deviation of the
/// estimate (kg m, of the complex value: the error's root mean square).
#[derive(Clone, Copy, Debug)]
pub struct PlaneEstimate {
    pub unbalance_kg_m: C64,
    pub std_kg_m: f64,
}

impl PlaneEstimate {
    pub fn new(unbalance_kg_m: C64, std_kg_m: f64) -> Self {
        Self {
            unbalance_kg_m,
            std_kg_m,
        }
    }

    /// One sigma of the amount (kg m) and of the angle (rad), the complex error taken as
    /// circular: half its variance along the unbalance, half across it.
    pub fn amount_and_angle_std(&self) -> (f64, f64) {
        let s = self.std_kg_m / std::f64::consts::SQRT_2;
        let a = self.unbalance_kg_m.norm();
        (
            s,
            if a > 0.0 {
                (s / a).min(std::f64::consts::PI)
            } else {
                std::f64::consts::PI
            },
        )
    }
}

/// A mass on a correction plane: at `radius_m` and `angle_rad` on the rotor (from the tacho
/// mark, in the direction of rotation), added or removed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneMass {
    pub plane: usize,
    pub mass_kg: f64,
    pub radius_m: f64,
    pub angle_rad: f64,
    pub removed: bool,
}

impl PlaneMass {
    /// The unbalance it adds to its plane, kg m (a removed mass adds the opposite).
    pub fn unbalance_kg_m(&self) -> C64 {
        let u = C64::from_polar(self.mass_kg * self.radius_m, self.angle_rad);
        if self.removed { -u } else { u }
    }
}

/// One plane's result: the unbalance and the correction that cancels it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PlaneBalance {
    /// 1-based, in the order of `unbalance.planes_mm`.
    pub plane: usize,
    pub position_mm: f64,
    pub amount_g_mm: f64,
    pub amount_std_g_mm: f64,
    pub angle_deg: f64,
    pub angle_std_deg: f64,
    /// `"remove"` or `"add"` (`balancing.correction`).
    pub correction: &'static str,
    pub correction_mass_mg: f64,
    pub correction_mass_std_mg: f64,
    pub correction_angle_deg: f64,
    pub correction_radius_mm: f64,
}

/// A method's result: the planes, the grades before and after, the verdict.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MethodResult {
    /// `"model"` or `"influence_coefficients"`.
    pub method: &'static str,
    pub planes: Vec<PlaneBalance>,
    /// The balance grade of the unbalance found, mm/s (ISO 21940-11: `e Omega_max`).
    pub grade_mm_s: f64,
    /// The grade expected after the correction: what the estimate does not know (one sigma
    /// of each plane), mm/s.
    pub residual_grade_mm_s: f64,
    pub target_grade_mm_s: f64,
    pub meets_target: bool,
}

/// The rotor's mass and top speed, for the balance grade.
#[derive(Clone, Copy, Debug)]
pub struct GradeBasis {
    pub rotor_mass_kg: f64,
    pub max_speed_rad_s: f64,
}

impl GradeBasis {
    /// `e Omega_max` with `e` the sum of the planes' unbalance over the rotor's mass, mm/s.
    pub fn grade_mm_s(&self, amounts_kg_m: impl IntoIterator<Item = f64>) -> f64 {
        amounts_kg_m.into_iter().sum::<f64>() / self.rotor_mass_kg * self.max_speed_rad_s * 1e3
    }
}

/// The corrections of `estimates` (one per plane, at `positions_mm`) by `spec`.
pub fn corrections(
    method: &'static str,
    estimates: &[PlaneEstimate],
    positions_mm: &[f64],
    spec: &BalancingSpec,
    basis: GradeBasis,
) -> Result<MethodResult, BalanceError> {
    if spec.radius_mm.len() != estimates.len() {
        return Err(BalanceError::Config(format!(
            "balancing.radius_mm has {} radii for {} planes (unbalance.planes_mm)",
            spec.radius_mm.len(),
            estimates.len()
        )));
    }
    let removed = spec.correction == CorrectionKind::Remove;
    let planes = estimates
        .iter()
        .zip(&spec.radius_mm)
        .enumerate()
        .map(|(i, (e, &r_mm))| {
            let (amount_std, angle_std) = e.amount_and_angle_std();
            let u = e.unbalance_kg_m;
            let angle = u.arg();
            // removing at the heavy spot, or adding opposite it
            let at = if removed {
                angle
            } else {
                angle + std::f64::consts::PI
            };
            PlaneBalance {
                plane: i + 1,
                position_mm: positions_mm.get(i).copied().unwrap_or(f64::NAN),
                amount_g_mm: u.norm() * 1e6,
                amount_std_g_mm: amount_std * 1e6,
                angle_deg: angle.to_degrees().rem_euclid(360.0),
                angle_std_deg: angle_std.to_degrees(),
                correction: if removed { "remove" } else { "add" },
                correction_mass_mg: u.norm() / (r_mm * 1e-3) * 1e6,
                correction_mass_std_mg: amount_std / (r_mm * 1e-3) * 1e6,
                correction_angle_deg: at.to_degrees().rem_euclid(360.0),
                correction_radius_mm: r_mm,
            }
        })
        .collect();
    let grade = basis.grade_mm_s(estimates.iter().map(|e| e.unbalance_kg_m.norm()));
    let residual = basis.grade_mm_s(estimates.iter().map(|e| e.std_kg_m));
    Ok(MethodResult {
        method,
        planes,
        grade_mm_s: grade,
        residual_grade_mm_s: residual,
        target_grade_mm_s: spec.target_grade_mm_s,
        meets_target: residual <= spec.target_grade_mm_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(correction: CorrectionKind) -> BalancingSpec {
        BalancingSpec {
            correction,
            radius_mm: vec![14.0, 14.0],
            target_grade_mm_s: 2.5,
            ..Default::default()
        }
    }

    #[test]
    fn the_thesis_correction_is_the_mass_at_the_heavy_spot() {
        // 4.7.1: 142 mg at 37 degrees and 160 mg at 240 degrees removed on the 28 mm disks
        let planes = [(142e-6, 37.0f64), (160e-6, 240.0f64)];
        let estimates: Vec<PlaneEstimate> = planes
            .iter()
            .map(|&(m, a)| PlaneEstimate::new(C64::from_polar(m * 14e-3, a.to_radians()), 0.0))
            .collect();
        let basis = GradeBasis {
            rotor_mass_kg: 0.2446,
            max_speed_rad_s: 150_000.0 * std::f64::consts::PI / 30.0,
        };
        let r = corrections(
            "model",
            &estimates,
            &[33.0, 58.0],
            &spec(CorrectionKind::Remove),
            basis,
        )
        .unwrap();
        for (p, &(m, a)) in r.planes.iter().zip(&planes) {
            assert!((p.correction_mass_mg - m * 1e6).abs() < 1e-9, "{p:?}");
            assert!((p.correction_angle_deg - a).abs() < 1e-9, "{p:?}");
            assert_eq!(p.correction, "remove");
        }
        // the grade of that unbalance: (142 + 160) mg x 14 mm over 244.6 g at 150 krpm
        let g = (302e-6 * 14e-3) / 0.2446 * 15_707.963 * 1e3;
        assert!(
            (r.grade_mm_s - g).abs() < 1e-3 * g,
            "{} against {g}",
            r.grade_mm_s
        );
        let add = corrections(
            "model",
            &estimates,
            &[33.0, 58.0],
            &spec(CorrectionKind::Add),
            basis,
        )
        .unwrap();
        assert!((add.planes[0].correction_angle_deg - 217.0).abs() < 1e-9);
        assert!((add.planes[1].correction_angle_deg - 60.0).abs() < 1e-9);
    }

    #[test]
    fn a_correction_mass_cancels_its_plane_unbalance() {
        let u = C64::from_polar(2.0e-6, 1.1);
        for correction in [CorrectionKind::Remove, CorrectionKind::Add] {
            let r = corrections(
                "model",
                &[PlaneEstimate::new(u, 0.0)],
                &[33.0],
                &BalancingSpec {
                    radius_mm: vec![14.0],
                    ..spec(correction)
                },
                GradeBasis {
                    rotor_mass_kg: 0.25,
                    max_speed_rad_s: 1.0e4,
                },
            )
            .unwrap();
            let p = &r.planes[0];
            let m = PlaneMass {
                plane: 0,
                mass_kg: p.correction_mass_mg * 1e-6,
                radius_m: p.correction_radius_mm * 1e-3,
                angle_rad: p.correction_angle_deg.to_radians(),
                removed: p.correction == "remove",
            };
            assert!((u + m.unbalance_kg_m()).norm() < 1e-15, "{correction:?}");
        }
    }
}
