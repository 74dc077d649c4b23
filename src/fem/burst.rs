//! Centrifugal stress of the active part and its burst speed: a rotating plane-stress disk with
//! a central hole (eqs 2.4-2.6 of the seed thesis), von Mises equivalent stress.

/// A rotating annular disk of one material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotatingDisk {
    pub inner_radius_m: f64,
    pub outer_radius_m: f64,
    pub density_kg_m3: f64,
    pub poisson_ratio: f64,
}

impl RotatingDisk {
    /// `(F_r, F_h)` of eq 2.4 at radius `r_m`: stresses per unit `rho Omega^2`, m^2.
    pub fn stress_factors_m2(&self, r_m: f64) -> (f64, f64) {
        let (ro, nu) = (self.outer_radius_m, self.poisson_ratio);
        let beta2 = (self.inner_radius_m / ro).powi(2);
        let c = (3.0 + nu) / 8.0 * ro * ro;
        let x = (ro / r_m).powi(2);
        let y = (r_m / ro).powi(2);
        let fr = c * (1.0 + beta2 * (1.0 - x) - y);
        let fh = c * (1.0 + beta2 * (1.0 + x) - (1.0 + 3.0 * nu) / (3.0 + nu) * y);
        (fr, fh)
    }

    /// Von Mises stress factor `F-bar` of eq 2.5 at radius `r_m`.
    pub fn equivalent_factor_m2(&self, r_m: f64) -> f64 {
        let (fr, fh) = self.stress_factors_m2(r_m);
        (fr * fr - fr * fh + fh * fh).sqrt()
    }

    /// Largest von Mises stress over the disk at `speed_rad_s`, and the radius where it is.
    pub fn max_equivalent_stress_pa(&self, speed_rad_s: f64) -> (f64, f64) {
        let (ri, ro) = (self.inner_radius_m, self.outer_radius_m);
        let n = 400;
        (0..=n)
            .map(|i| ri + (ro - ri) * i as f64 / n as f64)
            .map(|r| {
                (
                    self.density_kg_m3 * speed_rad_s.powi(2) * self.equivalent_factor_m2(r),
                    r,
                )
            })
            .fold((0.0, ri), |best, x| if x.0 > best.0 { x } else { best })
    }

    /// Speed at which the largest von Mises stress reaches `allowable_pa` (eq 2.6).
    pub fn burst_speed_rad_s(&self, allowable_pa: f64) -> f64 {
        let (sigma_at_unit, _) = self.max_equivalent_stress_pa(1.0);
        (allowable_pa / sigma_at_unit).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    const RPM: f64 = 2.0 * std::f64::consts::PI / 60.0;

    fn crovac_active_part() -> RotatingDisk {
        RotatingDisk {
            inner_radius_m: 0.004,
            outer_radius_m: 0.0175,
            density_kg_m3: 7700.0,
            poisson_ratio: 0.28,
        }
    }

    #[test]
    fn seed_burst_speed_and_stress() {
        // FACTS.md: S_UT = 700 MPa / 1.4 gives 152.7 krpm; 483 MPa at r_i at 150 krpm.
        let d = crovac_active_part();
        let burst_rpm = d.burst_speed_rad_s(700e6 / 1.4) / RPM;
        assert!((burst_rpm - 152_700.0).abs() < 100.0, "{burst_rpm}");
        let (s, r) = d.max_equivalent_stress_pa(150_000.0 * RPM);
        assert!((s / 1e6 - 483.0).abs() < 1.0, "{}", s / 1e6);
        assert!((r - 0.004).abs() < 1e-12, "maximum at the bore");
    }

    #[test]
    fn free_edges_carry_no_radial_stress() {
        let d = crovac_active_part();
        assert!(d.stress_factors_m2(0.004).0.abs() < 1e-15);
        assert!(d.stress_factors_m2(0.0175).0.abs() < 1e-15);
        // hoop stress at the bore in closed form: rho w^2 r_o^2 / 4 ((3 + nu) + (1 - nu) beta^2)
        let beta2 = (0.004f64 / 0.0175).powi(2);
        let exact = 0.0175f64.powi(2) / 4.0 * (3.28 + 0.72 * beta2);
        assert!((d.stress_factors_m2(0.004).1 - exact).abs() < 1e-15);
    }
}
