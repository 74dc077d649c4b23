//! Timoshenko beam element of an axisymmetric rotor: mass, gyroscopic and stiffness matrices.
//!
//! One element joins two nodes; each node carries one complex translation `u = ux + j uy` and
//! one complex rotation `phi = phi_y - j phi_x` (eq 3.1 of the seed thesis), so a planar 4x4
//! matrix serves both planes. DOF order: `[u1, phi1, u2, phi2]`. The matrices are the
//! consistent ones of a two-node Timoshenko element whose shape functions solve the static
//! Timoshenko beam exactly (shear parameter `Phi = 12 EI / (kappa G A L^2)`): translational
//! mass, rotary mass, gyroscopic matrix (the rotary matrix with polar instead of diametral
//! inertia) and stiffness. `Phi = 0` gives the Euler-Bernoulli (Rayleigh) element.

/// A 4x4 element matrix in DOF order `[u1, phi1, u2, phi2]`.
pub type Mat4 = [[f64; 4]; 4];

/// Elastic and inertial properties of an isotropic material.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub youngs_modulus_pa: f64,
    pub density_kg_m3: f64,
    pub poisson_ratio: f64,
    /// Hysteretic loss factor (structural damping).
    pub loss_factor: f64,
}

impl Material {
    pub fn shear_modulus_pa(&self) -> f64 {
        self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))
    }
}

/// A circular annulus (inner radius zero for a solid section).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Annulus {
    pub inner_radius_m: f64,
    pub outer_radius_m: f64,
}

impl Annulus {
    pub fn from_diameters(inner_diameter_m: f64, outer_diameter_m: f64) -> Self {
        Self {
            inner_radius_m: 0.5 * inner_diameter_m,
            outer_radius_m: 0.5 * outer_diameter_m,
        }
    }
    pub fn area_m2(&self) -> f64 {
        std::f64::consts::PI * (self.outer_radius_m.powi(2) - self.inner_radius_m.powi(2))
    }
    /// Second moment of area about a diameter.
    pub fn second_moment_m4(&self) -> f64 {
        std::f64::consts::PI / 4.0 * (self.outer_radius_m.powi(4) - self.inner_radius_m.powi(4))
    }
    /// Shear coefficient of a hollow circular section (Cowper, 1966).
    pub fn shear_coefficient(&self, poisson_ratio: f64) -> f64 {
        let m = self.inner_radius_m / self.outer_radius_m;
        let m2 = m * m;
        let nu = poisson_ratio;
        let a = (1.0 + m2).powi(2);
        6.0 * (1.0 + nu) * a / ((7.0 + 6.0 * nu) * a + (20.0 + 12.0 * nu) * m2)
    }
}

/// Section properties of one beam element, already summed over its layers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Section {
    /// E I of the structural layers, N m^2.
    pub bending_stiffness_n_m2: f64,
    /// kappa G A of the structural layers, N; `f64::INFINITY` for an Euler-Bernoulli element.
    pub shear_stiffness_n: f64,
    /// Mass per unit length of all layers, structural or not, kg/m.
    pub mass_per_length_kg_m: f64,
    /// Diametral rotary inertia per unit length (rho I summed over layers), kg m.
    pub transverse_inertia_per_length_kg_m: f64,
    /// Polar rotary inertia per unit length (rho I_p summed over layers), kg m.
    pub polar_inertia_per_length_kg_m: f64,
    /// Stiffness-weighted loss factor of the structural layers (rotating hysteretic damping).
    pub loss_factor: f64,
}

/// One two-node beam element.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeamElement {
    pub length_m: f64,
    pub section: Section,
}

impl BeamElement {
    /// Shear parameter `Phi = 12 EI / (kappa G A L^2)`.
    pub fn shear_parameter(&self) -> f64 {
        let s = &self.section;
        if s.shear_stiffness_n.is_infinite() {
            0.0
        } else {
            12.0 * s.bending_stiffness_n_m2 / (s.shear_stiffness_n * self.length_m.powi(2))
        }
    }

    /// Bending and shear stiffness matrix.
    pub fn stiffness(&self) -> Mat4 {
        let l = self.length_m;
        let p = self.shear_parameter();
        let c = self.section.bending_stiffness_n_m2 / (l.powi(3) * (1.0 + p));
        let (a, b, d, e) = (12.0, 6.0 * l, (4.0 + p) * l * l, (2.0 - p) * l * l);
        scale(
            c,
            [[a, b, -a, b], [b, d, -b, e], [-a, -b, a, -b], [b, e, -b, d]],
        )
    }

    /// Mass matrix: translational plus rotary (diametral) inertia.
    pub fn mass(&self) -> Mat4 {
        let t = self.translational_mass();
        let r = rotary_matrix(
            self.section.transverse_inertia_per_length_kg_m,
            self.length_m,
            self.shear_parameter(),
        );
        add(t, r)
    }

    /// Gyroscopic matrix `G` of the complex equation `M q'' - j Omega G q' + K q = f`.
    pub fn gyroscopic(&self) -> Mat4 {
        rotary_matrix(
            self.section.polar_inertia_per_length_kg_m,
            self.length_m,
            self.shear_parameter(),
        )
    }

    fn translational_mass(&self) -> Mat4 {
        let l = self.length_m;
        let p = self.shear_parameter();
        let c = self.section.mass_per_length_kg_m * l / (1.0 + p).powi(2);
        let m1 = 13.0 / 35.0 + 7.0 * p / 10.0 + p * p / 3.0;
        let m2 = (11.0 / 210.0 + 11.0 * p / 120.0 + p * p / 24.0) * l;
        let m3 = 9.0 / 70.0 + 3.0 * p / 10.0 + p * p / 6.0;
        let m4 = -(13.0 / 420.0 + 3.0 * p / 40.0 + p * p / 24.0) * l;
        let m5 = (1.0 / 105.0 + p / 60.0 + p * p / 120.0) * l * l;
        let m6 = -(1.0 / 140.0 + p / 60.0 + p * p / 120.0) * l * l;
        scale(
            c,
            [
                [m1, m2, m3, m4],
                [m2, m5, -m4, m6],
                [m3, -m4, m1, -m2],
                [m4, m6, -m2, m5],
            ],
        )
    }
}

/// The rotary-inertia matrix for an inertia per unit length `j` (diametral: mass matrix part;
/// polar: gyroscopic matrix).
fn rotary_matrix(j_per_length: f64, l: f64, p: f64) -> Mat4 {
    let c = j_per_length / (l * (1.0 + p).powi(2));
    let r1 = 6.0 / 5.0;
    let r2 = (1.0 / 10.0 - p / 2.0) * l;
    let r3 = (2.0 / 15.0 + p / 6.0 + p * p / 3.0) * l * l;
    let r4 = (-1.0 / 30.0 - p / 6.0 + p * p / 6.0) * l * l;
    scale(
        c,
        [
            [r1, r2, -r1, r2],
            [r2, r3, -r2, r4],
            [-r1, -r2, r1, -r2],
            [r2, r4, -r2, r3],
        ],
    )
}

fn scale(c: f64, mut m: Mat4) -> Mat4 {
    m.iter_mut().flatten().for_each(|x| *x *= c);
    m
}

fn add(mut a: Mat4, b: Mat4) -> Mat4 {
    for (ra, rb) in a.iter_mut().zip(b) {
        for (x, y) in ra.iter_mut().zip(rb) {
            *x += y;
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steel_rod(length_m: f64) -> BeamElement {
        let a = Annulus::from_diameters(0.0, 0.01);
        let steel = Material {
            youngs_modulus_pa: 200e9,
            density_kg_m3: 7900.0,
            poisson_ratio: 0.28,
            loss_factor: 0.0,
        };
        BeamElement {
            length_m,
            section: Section {
                bending_stiffness_n_m2: steel.youngs_modulus_pa * a.second_moment_m4(),
                shear_stiffness_n: a.shear_coefficient(0.28)
                    * steel.shear_modulus_pa()
                    * a.area_m2(),
                mass_per_length_kg_m: steel.density_kg_m3 * a.area_m2(),
                transverse_inertia_per_length_kg_m: steel.density_kg_m3 * a.second_moment_m4(),
                polar_inertia_per_length_kg_m: 2.0 * steel.density_kg_m3 * a.second_moment_m4(),
                loss_factor: 0.0,
            },
        }
    }

    #[test]
    fn rigid_translation_carries_the_element_mass() {
        // u = 1 at both nodes, no rotation: kinetic energy term q^T M q equals the mass.
        let e = steel_rod(0.02);
        let m = e.mass();
        let q = [1.0, 0.0, 1.0, 0.0];
        let mq: f64 = (0..4)
            .map(|i| (0..4).map(|j| q[i] * m[i][j] * q[j]).sum::<f64>())
            .sum();
        let mass = e.section.mass_per_length_kg_m * e.length_m;
        assert!((mq - mass).abs() < 1e-12 * mass, "{mq} vs {mass}");
    }

    #[test]
    fn rigid_motions_are_strain_free() {
        let e = steel_rod(0.013);
        let k = e.stiffness();
        let l = e.length_m;
        // translation, and rotation about node 1 (u = z * theta, phi = theta)
        for q in [[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, l, 1.0]] {
            for row in k {
                let f: f64 = row.iter().zip(q).map(|(a, b)| a * b).sum();
                assert!(f.abs() < 1e-6 * row[0].abs().max(1.0), "force {f}");
            }
        }
    }

    #[test]
    fn cantilever_tip_deflection_includes_shear() {
        // One element clamped at node 1, tip load P: w = P L^3 / (3 EI) + P L / (kappa G A).
        let e = steel_rod(0.015);
        let k = e.stiffness();
        // reduced 2x2 for [u2, phi2]
        let (a, b, c, d) = (k[2][2], k[2][3], k[3][2], k[3][3]);
        let det = a * d - b * c;
        let p = 1.0;
        let u2 = d / det * p;
        let s = e.section;
        let exact = p * e.length_m.powi(3) / (3.0 * s.bending_stiffness_n_m2)
            + p * e.length_m / s.shear_stiffness_n;
        assert!((u2 - exact).abs() < 1e-12 * exact, "{u2} vs {exact}");
    }

    #[test]
    fn cowper_coefficient_of_a_solid_section() {
        let a = Annulus::from_diameters(0.0, 0.01);
        let nu = 0.3;
        assert!((a.shear_coefficient(nu) - 6.0 * 1.3 / (7.0 + 1.8)).abs() < 1e-15);
    }
}
