//! Viscoelastic bearing supports: Maxwell-Wiechert O-ring mounts and the support that joins
//! ground, O-rings, bearing mass, ball stiffness and shaft.
//!
//! A Maxwell-Wiechert element is a spring `k0` in parallel with branches of a spring `k_i` in
//! series with a damper `c_i` (eq 4.12-4.13 of the seed): `K(s) = k0 + sum k_i s / (s + k_i/c_i)`.
//! In the time domain each branch is one first-order state `z_i`, the displacement between its
//! spring and damper (eqs 4.16-4.17): `z_i' = (k_i/c_i)(x - z_i)`, and the element pushes on
//! the bearing mass with `F = -(k0 + sum k_i) x + sum k_i z_i`.

use super::eigen::C64;

/// One spring-damper branch of a Maxwell-Wiechert element.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaxwellBranch {
    pub stiffness_n_m: f64,
    pub damping_ns_m: f64,
}

impl MaxwellBranch {
    /// Relaxation rate `k / c` of the branch, 1/s.
    pub fn relaxation_rate_per_s(&self) -> f64 {
        self.stiffness_n_m / self.damping_ns_m
    }
}

/// A Maxwell-Wiechert element with any number of branches.
#[derive(Clone, Debug, PartialEq)]
pub struct MaxwellWiechert {
    pub k0_n_m: f64,
    pub branches: Vec<MaxwellBranch>,
}

impl MaxwellWiechert {
    /// Complex stiffness `K(s)` of eq 4.13.
    pub fn complex_stiffness(&self, s: C64) -> C64 {
        self.branches
            .iter()
            .fold(C64::new(self.k0_n_m, 0.0), |acc, b| {
                acc + b.stiffness_n_m * s / (s + b.relaxation_rate_per_s())
            })
    }

    /// Complex stiffness at frequency `freq_hz` (`s = j 2 pi f`).
    pub fn complex_stiffness_at_hz(&self, freq_hz: f64) -> C64 {
        self.complex_stiffness(C64::new(0.0, 2.0 * std::f64::consts::PI * freq_hz))
    }

    /// Stiffness at the instant of a step: `k0 + sum k_i`.
    pub fn instantaneous_stiffness_n_m(&self) -> f64 {
        self.k0_n_m + self.branches.iter().map(|b| b.stiffness_n_m).sum::<f64>()
    }

    /// `count` identical elements acting in parallel.
    pub fn in_parallel(&self, count: f64) -> MaxwellWiechert {
        MaxwellWiechert {
            k0_n_m: self.k0_n_m * count,
            branches: self
                .branches
                .iter()
                .map(|b| MaxwellBranch {
                    stiffness_n_m: b.stiffness_n_m * count,
                    damping_ns_m: b.damping_ns_m * count,
                })
                .collect(),
        }
    }
}

/// One bearing support: ground - mount - bearing mass - ball stiffness - shaft node.
#[derive(Clone, Debug, PartialEq)]
pub struct Support {
    /// Shaft node the bearing sits on.
    pub node: usize,
    /// Mass between the mount and the balls (the bearing, 7 g on the prototype).
    pub bearing_mass_kg: f64,
    /// Radial contact stiffness of the balls, bearing mass to shaft.
    pub ball_stiffness_n_m: f64,
    /// The mount as a whole (all O-rings of the support in parallel).
    pub mount: MaxwellWiechert,
    /// Extra viscous damping of the mount, bearing mass to ground.
    pub viscous_damping_ns_m: f64,
}

impl Support {
    /// Complex stiffness of the mount with its viscous damper at `s`.
    pub fn mount_stiffness(&self, s: C64) -> C64 {
        self.mount.complex_stiffness(s) + s * self.viscous_damping_ns_m
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The seed's per-O-ring element (Table 4.5).
    pub(crate) fn table_4_5() -> MaxwellWiechert {
        MaxwellWiechert {
            k0_n_m: 2.25e5,
            branches: vec![
                MaxwellBranch {
                    stiffness_n_m: 1.42e6,
                    damping_ns_m: 86.47,
                },
                MaxwellBranch {
                    stiffness_n_m: 7.88e5,
                    damping_ns_m: 3.03e3,
                },
            ],
        }
    }

    #[test]
    fn complex_stiffness_matches_eq_4_13_written_out() {
        // K(jw) = k0 + sum k_i (w^2 tau_i^2 + j w tau_i) / (1 + w^2 tau_i^2), tau_i = c_i / k_i
        let mw = table_4_5();
        for f in [10.0, 500.0, 2000.0, 3750.0, 20_000.0] {
            let w = 2.0 * std::f64::consts::PI * f;
            let (mut re, mut im) = (mw.k0_n_m, 0.0);
            for b in &mw.branches {
                let tau = b.damping_ns_m / b.stiffness_n_m;
                let d = 1.0 + (w * tau).powi(2);
                re += b.stiffness_n_m * (w * tau).powi(2) / d;
                im += b.stiffness_n_m * w * tau / d;
            }
            let k = mw.complex_stiffness_at_hz(f);
            assert!((k.re - re).abs() < 1e-9 * re && (k.im - im).abs() < 1e-9 * re.max(im));
        }
    }

    #[test]
    fn table_4_5_at_2_khz_is_per_o_ring() {
        // FACTS.md: at 2 kHz this fit gives k' = 1.54e6 and k'' = 0.70e6 N/m.
        let k = table_4_5().complex_stiffness_at_hz(2000.0);
        assert!((k.re / 1.54e6 - 1.0).abs() < 0.005, "k' = {}", k.re);
        assert!((k.im / 0.70e6 - 1.0).abs() < 0.01, "k'' = {}", k.im);
    }

    #[test]
    fn limits_and_parallel_combination() {
        let mw = table_4_5();
        assert!((mw.complex_stiffness(C64::new(0.0, 0.0)).re - 2.25e5).abs() < 1e-9);
        let inf = mw.complex_stiffness_at_hz(1e9);
        assert!((inf.re / mw.instantaneous_stiffness_n_m() - 1.0).abs() < 1e-6);
        let two = mw.in_parallel(2.0).complex_stiffness_at_hz(1234.0);
        let one = mw.complex_stiffness_at_hz(1234.0);
        assert!((two - one * 2.0).norm() < 1e-9 * one.norm());
    }
}
