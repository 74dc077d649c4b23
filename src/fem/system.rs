//! A linear rotor system in complex coordinates (second-order DOFs plus first-order internal
//! states of viscoelastic mounts): its state matrix at a speed, its eigenmodes, its dynamic
//! stiffness at a frequency, and its projection onto a reduced basis.
//!
//! Equations, with `q` the complex DOFs and `z` the mount states:
//! ```text
//! M q'' + (C - j Omega G) q' + (K + j sgn(w - Omega) K''_r) q - Kqz z = f
//! z' = Bzq q - R z            (R diagonal: branch relaxation rates)
//! ```
//! `K''_r` is the rotating hysteretic damping of the shaft: its sign follows the whirl seen from
//! the rotor, `w - Omega`, so it cannot enter a linear state matrix directly. Eigenmodes are
//! computed without it and then given its first-order eigenvalue shift
//! `y^H dA x / (y^H x)` with each mode's own sign; the error is of order `eta^2`. Synchronous
//! whirl (`w = Omega`, unbalance response) strains the rotor statically, so there the term is 0.

use super::FemError;
use super::eigen::{C64, complex_eigen, dot_h, real_mul};
use nalgebra::{DMatrix, DVector};

/// The matrices of a linear rotor system.
#[derive(Clone, Debug)]
pub struct SystemMatrices {
    pub mass: DMatrix<f64>,
    /// Stiffness with the mounts at their instantaneous stiffness `k0 + sum k_i`.
    pub stiffness: DMatrix<f64>,
    pub gyroscopic: DMatrix<f64>,
    /// Non-rotating viscous damping.
    pub damping: DMatrix<f64>,
    /// Rotating hysteretic stiffness `K''_r`.
    pub hysteretic: DMatrix<f64>,
    /// `Kqz` (DOFs x states): force on the DOFs per unit internal state.
    pub state_coupling: DMatrix<f64>,
    /// `Bzq` (states x DOFs): rate of each state per unit DOF displacement.
    pub state_input: DMatrix<f64>,
    /// Diagonal of `R`, 1/s.
    pub relaxation_per_s: DVector<f64>,
}

/// A linear system ready for eigen and frequency-response analysis.
#[derive(Clone, Debug)]
pub struct LinearSystem {
    pub matrices: SystemMatrices,
    mass_cholesky: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    /// What the state matrix needs, formed at its first use: a full-size system that only
    /// ever gives frequency responses (an unbalance sweep) never pays for the inverse.
    state_parts: std::sync::OnceLock<StateParts>,
}

#[derive(Clone, Debug)]
struct StateParts {
    mass_inv: DMatrix<f64>,
    mass_inv_hysteretic: DMatrix<f64>,
    /// Velocity states are `q' / velocity_scale`, which balances the state matrix (its
    /// stiffness block would otherwise dwarf the identity block by many decades).
    velocity_scale: f64,
}

/// One eigenmode of the system at one speed.
#[derive(Clone, Debug)]
pub struct SystemMode {
    /// Pole including the rotating hysteretic damping (first order).
    pub eigenvalue: C64,
    /// Pole without rotating hysteretic damping (the synchronous-whirl value).
    pub eigenvalue_elastic: C64,
    /// DOF part of the right eigenvector, unit norm.
    pub shape: DVector<C64>,
}

impl SystemMode {
    pub fn freq_hz(&self) -> f64 {
        self.eigenvalue.im / (2.0 * std::f64::consts::PI)
    }
    /// Damping ratio `-Re(s) / |s|`.
    pub fn damping_ratio(&self) -> f64 {
        damping_ratio(self.eigenvalue)
    }
    /// Vector used to follow a mode from one speed to the next: the shape with its velocity
    /// direction, so that forward and backward whirl of one shape stay apart.
    pub fn tracking_vector(&self) -> DVector<C64> {
        let n = self.eigenvalue.norm();
        let dir = if n > 0.0 {
            self.eigenvalue / n
        } else {
            C64::new(0.0, 0.0)
        };
        let k = self.shape.len();
        let mut v = DVector::zeros(2 * k);
        for i in 0..k {
            v[i] = self.shape[i] * dir;
            v[k + i] = self.shape[i];
        }
        let norm = v.norm();
        if norm > 0.0 {
            v /= C64::new(norm, 0.0);
        }
        v
    }
}

pub fn damping_ratio(s: C64) -> f64 {
    let n = s.norm();
    if n > 0.0 { -s.re / n } else { 0.0 }
}

/// Modal assurance criterion of two complex vectors.
pub fn mac(a: &DVector<C64>, b: &DVector<C64>) -> f64 {
    let ab = dot_h(a, b).norm_sqr();
    let aa = dot_h(a, a).re;
    let bb = dot_h(b, b).re;
    if aa > 0.0 && bb > 0.0 {
        ab / (aa * bb)
    } else {
        0.0
    }
}

impl LinearSystem {
    pub fn new(matrices: SystemMatrices) -> Result<Self, FemError> {
        let mass_cholesky =
            matrices.mass.clone().cholesky().ok_or_else(|| {
                FemError::Numerical("mass matrix is not positive definite".into())
            })?;
        Ok(Self {
            matrices,
            mass_cholesky,
            state_parts: std::sync::OnceLock::new(),
        })
    }

    fn state_parts(&self) -> &StateParts {
        self.state_parts.get_or_init(|| {
            let mass_inv = self.mass_cholesky.inverse();
            let mass_inv_hysteretic = &mass_inv * &self.matrices.hysteretic;
            let stiffness_scale = (&mass_inv * &self.matrices.stiffness).norm()
                / (self.matrices.mass.nrows() as f64).sqrt();
            let velocity_scale = if stiffness_scale > 0.0 {
                stiffness_scale.sqrt()
            } else {
                1.0
            };
            StateParts {
                mass_inv,
                mass_inv_hysteretic,
                velocity_scale,
            }
        })
    }

    pub fn dof_count(&self) -> usize {
        self.matrices.mass.nrows()
    }

    pub fn internal_state_count(&self) -> usize {
        self.matrices.relaxation_per_s.len()
    }

    /// Dimension of the first-order state `[q' / s; q; z]`.
    pub fn state_dim(&self) -> usize {
        2 * self.dof_count() + self.internal_state_count()
    }

    /// State matrix at spin speed `speed_rad_s`, without rotating hysteretic damping.
    pub fn state_matrix(&self, speed_rad_s: f64) -> DMatrix<C64> {
        let m = &self.matrices;
        let (n, nz) = (self.dof_count(), self.internal_state_count());
        let mut a = DMatrix::<C64>::zeros(2 * n + nz, 2 * n + nz);
        // -M^-1 (C - j Omega G)
        let parts = self.state_parts();
        let mc = &parts.mass_inv * &m.damping;
        let mg = &parts.mass_inv * &m.gyroscopic;
        let mk = &parts.mass_inv * &m.stiffness;
        let mkz = &parts.mass_inv * &m.state_coupling;
        let s = parts.velocity_scale;
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = C64::new(-mc[(i, j)], speed_rad_s * mg[(i, j)]);
                a[(i, n + j)] = C64::new(-mk[(i, j)] / s, 0.0);
            }
            for j in 0..nz {
                a[(i, 2 * n + j)] = C64::new(mkz[(i, j)] / s, 0.0);
            }
            a[(n + i, i)] = C64::new(s, 0.0);
        }
        for i in 0..nz {
            for j in 0..n {
                a[(2 * n + i, n + j)] = C64::new(m.state_input[(i, j)], 0.0);
            }
            a[(2 * n + i, 2 * n + i)] = C64::new(-m.relaxation_per_s[i], 0.0);
        }
        a
    }

    /// All eigenmodes at spin speed `speed_rad_s`.
    pub fn eigenmodes(&self, speed_rad_s: f64) -> Result<Vec<SystemMode>, FemError> {
        let n = self.dof_count();
        let eig = complex_eigen(self.state_matrix(speed_rad_s))?;
        let modes = eig
            .values
            .iter()
            .enumerate()
            .map(|(k, &lambda)| {
                let x = eig.right.column(k);
                let y = eig.left.column(k);
                let xq = x.rows(n, n).into_owned();
                let sign = (lambda.im - speed_rad_s).signum();
                let shift = if lambda.im == speed_rad_s {
                    C64::new(0.0, 0.0)
                } else {
                    // y^H dA x with dA = [0, -j sgn M^-1 K''_r / s, 0; 0 ...]
                    let yv = y.rows(0, n).into_owned();
                    let parts = self.state_parts();
                    let dax = real_mul(&parts.mass_inv_hysteretic, &xq)
                        * C64::new(0.0, -sign / parts.velocity_scale);
                    let yx = dot_h(&y.into_owned(), &x.into_owned());
                    if yx.norm() > 0.0 {
                        dot_h(&yv, &dax) / yx
                    } else {
                        C64::new(0.0, 0.0)
                    }
                };
                let norm = xq.norm();
                let shape = if norm > 0.0 {
                    xq / C64::new(norm, 0.0)
                } else {
                    xq
                };
                SystemMode {
                    eigenvalue: lambda + shift,
                    eigenvalue_elastic: lambda,
                    shape,
                }
            })
            .collect();
        Ok(modes)
    }

    /// Dynamic stiffness `D` such that `D q = f` for harmonic motion `e^{j w t}` at spin speed
    /// `speed_rad_s`, with the mount states condensed and the hysteretic sign of `w - Omega`.
    pub fn dynamic_stiffness(&self, freq_rad_s: f64, speed_rad_s: f64) -> DMatrix<C64> {
        let m = &self.matrices;
        let w = freq_rad_s;
        let sign = (w - speed_rad_s).signum() * f64::from(w != speed_rad_s);
        let n = self.dof_count();
        let mut d = DMatrix::<C64>::from_fn(n, n, |i, j| {
            C64::new(
                m.stiffness[(i, j)] - w * w * m.mass[(i, j)]
                    + w * speed_rad_s * m.gyroscopic[(i, j)],
                w * m.damping[(i, j)] + sign * m.hysteretic[(i, j)],
            )
        });
        // - Kqz (j w + R)^-1 Bzq
        for z in 0..self.internal_state_count() {
            let g = C64::new(1.0, 0.0) / C64::new(m.relaxation_per_s[z], w);
            for i in 0..n {
                let kiz = m.state_coupling[(i, z)];
                if kiz == 0.0 {
                    continue;
                }
                for j in 0..n {
                    let bzj = m.state_input[(z, j)];
                    if bzj != 0.0 {
                        d[(i, j)] -= g * (kiz * bzj);
                    }
                }
            }
        }
        d
    }

    /// The system projected onto the columns of `basis` (DOFs x reduced DOFs).
    pub fn project(&self, basis: &DMatrix<f64>) -> Result<LinearSystem, FemError> {
        let m = &self.matrices;
        let p = |a: &DMatrix<f64>| {
            let r = basis.transpose() * a * basis;
            (&r + r.transpose()) * 0.5
        };
        LinearSystem::new(SystemMatrices {
            mass: p(&m.mass),
            stiffness: p(&m.stiffness),
            gyroscopic: p(&m.gyroscopic),
            damping: p(&m.damping),
            hysteretic: p(&m.hysteretic),
            state_coupling: basis.transpose() * &m.state_coupling,
            state_input: &m.state_input * basis,
            relaxation_per_s: m.relaxation_per_s.clone(),
        })
    }
}
