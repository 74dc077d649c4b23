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
    /// What the state matrix needs, formed at its first use: a full-size system that only
    /// ever gives frequency responses (an unbalance sweep) never pays for the inverse.
    state_parts: std::sync::OnceLock<StateParts>,
    /// The mount-state terms of the dynamic stiffness, formed at its first use.
    state_terms: std::sync::OnceLock<StateTerms>,
}

/// `Kqz diag(1 / (j w + R)) Bzq` as a sum of rank-one terms `h(w) r l^T`: the states that act
/// on the same DOFs (the branches of one mount) share one term, so a frequency costs one
/// outer product per mount instead of one per branch. Exact for any `Kqz` and `Bzq`: a
/// state whose column and row are not parallel to another's gets its own term.
#[derive(Clone, Debug)]
struct StateTerms {
    groups: Vec<StateGroup>,
}

#[derive(Clone, Debug)]
struct StateGroup {
    /// Unit column direction (`Kqz` side).
    right: Vec<f64>,
    /// Unit row direction (`Bzq` side).
    left: Vec<f64>,
    /// `(state, |Kqz col| |Bzq row|)`.
    states: Vec<(usize, f64)>,
}

impl StateTerms {
    fn of(m: &SystemMatrices) -> Self {
        let unit = |v: Vec<f64>| -> (Vec<f64>, f64) {
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            match norm > 0.0 {
                true => (v.into_iter().map(|x| x / norm).collect(), norm),
                false => (v, 0.0),
            }
        };
        let parallel = |a: &[f64], b: &[f64]| {
            let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
            (dot - 1.0).abs() <= 1e-12
        };
        let mut groups: Vec<StateGroup> = Vec::new();
        for z in 0..m.relaxation_per_s.len() {
            let (right, kn) = unit(m.state_coupling.column(z).iter().copied().collect());
            let (left, bn) = unit(m.state_input.row(z).iter().copied().collect());
            if kn == 0.0 || bn == 0.0 {
                continue;
            }
            match groups
                .iter_mut()
                .find(|g| parallel(&g.right, &right) && parallel(&g.left, &left))
            {
                Some(g) => g.states.push((z, kn * bn)),
                None => groups.push(StateGroup {
                    right,
                    left,
                    states: vec![(z, kn * bn)],
                }),
            }
        }
        Self { groups }
    }

    /// `out -= sum_g (sum_z c_z f(z)) r_g l_g^T` (column-major `n x n`): the mount states
    /// condensed, with `f(z) = (s + R_z)^-1` at the pole or frequency in question.
    fn subtract(&self, n: usize, out: &mut [C64], f: impl Fn(usize) -> C64) {
        for g in &self.groups {
            let h: C64 = g.states.iter().map(|&(z, c)| f(z) * c).sum();
            for (j, &uj) in g.left.iter().enumerate() {
                if uj == 0.0 {
                    continue;
                }
                let col = &mut out[j * n..(j + 1) * n];
                let huj = h * uj;
                for (d, &ri) in col.iter_mut().zip(&g.right) {
                    *d -= huj * ri;
                }
            }
        }
    }
}

/// LU factors (partial pivoting) of a system's dynamic stiffness, in reused buffers.
pub struct HarmonicSolver<'a> {
    system: &'a LinearSystem,
    n: usize,
    /// The dynamic stiffness as assembled (column-major).
    assembled: Vec<C64>,
    /// Column-major `L` (unit diagonal, below) and `U` (on and above), real and imaginary
    /// parts apart so that the elimination's inner loops vectorise.
    re: Vec<f64>,
    im: Vec<f64>,
    /// Row swapped with row `k` at step `k`.
    pivots: Vec<usize>,
}

impl HarmonicSolver<'_> {
    /// Factors the dynamic stiffness at `freq_rad_s` and spin speed `speed_rad_s`.
    pub fn factor(&mut self, freq_rad_s: f64, speed_rad_s: f64) -> Result<(), FemError> {
        self.system
            .fill_dynamic_stiffness(freq_rad_s, speed_rad_s, &mut self.assembled);
        self.factor_assembled().map_err(|()| {
            FemError::Numerical(format!(
                "dynamic stiffness singular at {freq_rad_s} rad/s, speed {speed_rad_s} rad/s"
            ))
        })
    }

    /// Factors the elastic `D(s)` at a complex pole `s` (`pole_stiffness`); `false` when it is
    /// exactly singular (`s` is an eigenvalue to the last bit).
    pub fn factor_pole(&mut self, pole: C64, speed_rad_s: f64) -> bool {
        self.system
            .fill_pole_stiffness(pole, speed_rad_s, &mut self.assembled);
        self.factor_assembled().is_ok()
    }

    /// LU factors of `assembled`; `Err` on a zero or non-finite pivot.
    fn factor_assembled(&mut self) -> Result<(), ()> {
        let n = self.n;
        for (k, d) in self.assembled.iter().enumerate() {
            self.re[k] = d.re;
            self.im[k] = d.im;
        }
        let (re, im) = (&mut self.re, &mut self.im);
        for k in 0..n {
            let mut p = k;
            let mut size = -1.0;
            for i in k..n {
                let s = re[k * n + i].powi(2) + im[k * n + i].powi(2);
                if s > size {
                    (p, size) = (i, s);
                }
            }
            if size == 0.0 || !size.is_finite() {
                return Err(());
            }
            self.pivots[k] = p;
            if p != k {
                for j in 0..n {
                    re.swap(j * n + k, j * n + p);
                    im.swap(j * n + k, j * n + p);
                }
            }
            // column k below the pivot divided by it
            let (pr, pi) = (re[k * n + k], im[k * n + k]);
            let (ir, ii) = (pr / size, -pi / size);
            for i in k + 1..n {
                let (xr, xi) = (re[k * n + i], im[k * n + i]);
                re[k * n + i] = xr * ir - xi * ii;
                im[k * n + i] = xr * ii + xi * ir;
            }
            // the trailing columns less column k times row k
            let (re_head, re_tail) = re.split_at_mut((k + 1) * n);
            let (im_head, im_tail) = im.split_at_mut((k + 1) * n);
            let (lr, li) = (
                &re_head[k * n + k + 1..(k + 1) * n],
                &im_head[k * n + k + 1..(k + 1) * n],
            );
            for (cr, ci) in re_tail.chunks_exact_mut(n).zip(im_tail.chunks_exact_mut(n)) {
                let (ar, ai) = (cr[k], ci[k]);
                if ar == 0.0 && ai == 0.0 {
                    continue;
                }
                for (((xr, xi), &l_r), &l_i) in cr[k + 1..]
                    .iter_mut()
                    .zip(ci[k + 1..].iter_mut())
                    .zip(lr)
                    .zip(li)
                {
                    *xr -= l_r * ar - l_i * ai;
                    *xi -= l_r * ai + l_i * ar;
                }
            }
        }
        Ok(())
    }

    /// Solves `D x = b` in place with the last factors.
    pub fn solve(&self, b: &mut [C64]) {
        let n = self.n;
        for k in 0..n {
            b.swap(k, self.pivots[k]);
        }
        for k in 0..n {
            let (head, tail) = b.split_at_mut(k + 1);
            let bk = head[k];
            let below = k * n + k + 1..(k + 1) * n;
            let (lr, li) = (&self.re[below.clone()], &self.im[below]);
            for ((x, &r), &i) in tail.iter_mut().zip(lr).zip(li) {
                *x -= C64::new(r, i) * bk;
            }
        }
        for k in (0..n).rev() {
            b[k] /= C64::new(self.re[k * n + k], self.im[k * n + k]);
            let bk = b[k];
            let (ur, ui) = (&self.re[k * n..k * n + k], &self.im[k * n..k * n + k]);
            for ((x, &r), &i) in b.iter_mut().zip(ur).zip(ui) {
                *x -= C64::new(r, i) * bk;
            }
        }
    }

    /// Solves `D^H x = b` in place with the last factors (`P D = L U`, so `D^H = U^H L^H P`).
    pub fn solve_adjoint(&self, b: &mut [C64]) {
        let n = self.n;
        // U^H w = b, forward: row i of U^H is column i of U, conjugated
        for i in 0..n {
            let (ur, ui) = (&self.re[i * n..i * n + i], &self.im[i * n..i * n + i]);
            let s: C64 = b[..i]
                .iter()
                .zip(ur)
                .zip(ui)
                .map(|((w, &r), &im)| C64::new(r, -im) * w)
                .sum();
            b[i] = (b[i] - s) / C64::new(self.re[i * n + i], -self.im[i * n + i]);
        }
        // L^H v = w, backward, unit diagonal: row i of L^H is column i of L below the diagonal
        for i in (0..n).rev() {
            let (lr, li) = (
                &self.re[i * n + i + 1..(i + 1) * n],
                &self.im[i * n + i + 1..(i + 1) * n],
            );
            let s: C64 = b[i + 1..]
                .iter()
                .zip(lr)
                .zip(li)
                .map(|((v, &r), &im)| C64::new(r, -im) * v)
                .sum();
            b[i] -= s;
        }
        for k in (0..n).rev() {
            b.swap(k, self.pivots[k]);
        }
    }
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

pub(super) fn not_positive_definite() -> FemError {
    FemError::Numerical("mass matrix is not positive definite".into())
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
        // checked on the band factors (the mass' inverse is formed only if the state matrix
        // is asked for)
        if !super::banded::positive_definite(&matrices.mass) {
            return Err(not_positive_definite());
        }
        Ok(Self::with_positive_mass(matrices))
    }

    /// A system whose mass the caller has found positive definite.
    pub(super) fn with_positive_mass(matrices: SystemMatrices) -> Self {
        Self {
            matrices,
            state_parts: std::sync::OnceLock::new(),
            state_terms: std::sync::OnceLock::new(),
        }
    }

    fn state_parts(&self) -> &StateParts {
        self.state_parts.get_or_init(|| {
            // positive definite (checked in `new`); an LU stands in should rounding make the
            // Cholesky factorisation fail, and NaN, which no eigen-solve accepts, if both do
            let mass = &self.matrices.mass;
            let mass_inv = mass
                .clone()
                .cholesky()
                .map(|c| c.inverse())
                .or_else(|| mass.clone().try_inverse())
                .unwrap_or_else(|| DMatrix::from_element(mass.nrows(), mass.ncols(), f64::NAN));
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
        let n = self.dof_count();
        let mut d = DMatrix::<C64>::zeros(n, n);
        self.fill_dynamic_stiffness(freq_rad_s, speed_rad_s, d.as_mut_slice());
        d
    }

    /// `dynamic_stiffness` into `out` (column-major, `n x n`).
    fn fill_dynamic_stiffness(&self, freq_rad_s: f64, speed_rad_s: f64, out: &mut [C64]) {
        let m = &self.matrices;
        let w = freq_rad_s;
        let sign = (w - speed_rad_s).signum() * f64::from(w != speed_rad_s);
        let (w2, wo) = (w * w, w * speed_rad_s);
        let parts = (
            m.stiffness.as_slice(),
            m.mass.as_slice(),
            m.gyroscopic.as_slice(),
            m.damping.as_slice(),
            m.hysteretic.as_slice(),
        );
        for (k, d) in out.iter_mut().enumerate() {
            *d = C64::new(
                parts.0[k] - w2 * parts.1[k] + wo * parts.2[k],
                w * parts.3[k] + sign * parts.4[k],
            );
        }
        // - Kqz (j w + R)^-1 Bzq, one rank-one term per group of states on the same DOFs
        let terms = self.state_terms.get_or_init(|| StateTerms::of(m));
        terms.subtract(self.dof_count(), out, |z| {
            C64::new(1.0, 0.0) / C64::new(m.relaxation_per_s[z], w)
        });
    }

    /// The elastic dynamic stiffness at a complex pole `s` (no rotating hysteretic damping):
    /// `D(s) = s^2 M + s (C - j Omega G) + K - Kqz (s I + R)^-1 Bzq`, whose singular points are
    /// the poles of the state matrix (`D(j w)` is `dynamic_stiffness` without `K''_r`).
    pub(super) fn fill_pole_stiffness(&self, pole: C64, speed_rad_s: f64, out: &mut [C64]) {
        let m = &self.matrices;
        let s2 = pole * pole;
        // s (C - j Omega G) = s C + (-j s Omega) G
        let sg = C64::new(0.0, -speed_rad_s) * pole;
        let parts = (
            m.stiffness.as_slice(),
            m.mass.as_slice(),
            m.gyroscopic.as_slice(),
            m.damping.as_slice(),
        );
        for (k, d) in out.iter_mut().enumerate() {
            *d = C64::new(parts.0[k], 0.0) + s2 * parts.1[k] + pole * parts.3[k] + sg * parts.2[k];
        }
        let terms = self.state_terms.get_or_init(|| StateTerms::of(m));
        terms.subtract(self.dof_count(), out, |z| {
            C64::new(1.0, 0.0) / (pole + m.relaxation_per_s[z])
        });
    }

    /// `D'(s) x` (the derivative of `fill_pole_stiffness` in `s`) into `out`:
    /// `(2 s M + C - j Omega G + Kqz (s I + R)^-2 Bzq) x`.
    pub(super) fn pole_stiffness_derivative_mul(
        &self,
        pole: C64,
        speed_rad_s: f64,
        x: &[C64],
        out: &mut [C64],
    ) {
        let m = &self.matrices;
        let n = self.dof_count();
        let (two_s, jw) = (pole * 2.0, C64::new(0.0, -speed_rad_s));
        out.iter_mut().for_each(|o| *o = C64::new(0.0, 0.0));
        let (ms, cs, gs) = (
            m.mass.as_slice(),
            m.damping.as_slice(),
            m.gyroscopic.as_slice(),
        );
        for (j, &xj) in x.iter().enumerate() {
            let col = j * n..(j + 1) * n;
            for (((o, &mm), &c), &g) in out
                .iter_mut()
                .zip(&ms[col.clone()])
                .zip(&cs[col.clone()])
                .zip(&gs[col])
            {
                *o += (two_s * mm + c + jw * g) * xj;
            }
        }
        let terms = self.state_terms.get_or_init(|| StateTerms::of(m));
        for g in &terms.groups {
            let h: C64 = g
                .states
                .iter()
                .map(|&(z, c)| {
                    let r = pole + m.relaxation_per_s[z];
                    C64::new(c, 0.0) / (r * r)
                })
                .sum();
            let lx: C64 = g.left.iter().zip(x).map(|(&l, &xi)| xi * l).sum();
            for (o, &r) in out.iter_mut().zip(&g.right) {
                *o += h * lx * r;
            }
        }
    }

    /// A workspace that factors the dynamic stiffness at one frequency and speed after another
    /// and solves with it, allocating once.
    pub fn harmonic_solver(&self) -> HarmonicSolver<'_> {
        let n = self.dof_count();
        HarmonicSolver {
            system: self,
            n,
            assembled: vec![C64::new(0.0, 0.0); n * n],
            re: vec![0.0; n * n],
            im: vec![0.0; n * n],
            pivots: vec![0; n],
        }
    }

    /// The system projected onto the columns of `basis` (DOFs x reduced DOFs).
    pub fn project(&self, basis: &DMatrix<f64>) -> Result<LinearSystem, FemError> {
        let m = &self.matrices;
        let p = |a: &DMatrix<f64>| super::products::congruence(a, basis);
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
