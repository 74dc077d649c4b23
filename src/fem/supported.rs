//! The supported rotor: the free rotor joined to ground through its supports, assembled into a
//! full linear system and reduced to a small one for speed sweeps.
//!
//! DOFs: the shaft's `2 N` (translation, rotation per node), then one translation per bearing
//! mass. Internal states: one per Maxwell-Wiechert branch per support.
//!
//! Reduction: the undamped modes of the full system at standstill (mounts at their
//! instantaneous stiffness) up to a cut-off frequency, plus the static deflection under a unit
//! force at each bearing mass (where the mount states act), orthogonalised and turned into
//! M-orthonormal Ritz vectors. Gyroscopic, damping, hysteretic and mount-state terms are
//! projected; each speed then needs only a small state-space eigen-solve.

use super::FemError;
use super::banded::{Pencil, shifted_solve};
use super::eigen::{C64, real_mul, real_tr_mul, symmetric_generalized};
use super::products::{ColumnSpans, congruence};
use super::rotor::{PointMass, Rotor, RotorMatrices};
use super::support::Support;
use super::system::{LinearSystem, SystemMatrices};
use nalgebra::{DMatrix, DVector};

/// Which of the two equivalent systems an analysis runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fidelity {
    /// The reduced-order model: fast, used for everything by default.
    Reduced,
    /// The full model: every shaft DOF, for checking the reduction.
    Full,
}

/// Options of the reduced-order model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReductionOptions {
    /// Standstill modes up to this frequency are kept.
    pub max_mode_freq_hz: f64,
}

impl Default for ReductionOptions {
    fn default() -> Self {
        Self {
            max_mode_freq_hz: 40_000.0,
        }
    }
}

/// The supported rotor with its full and reduced systems.
#[derive(Clone, Debug)]
pub struct SupportedRotor {
    pub rotor: Rotor,
    pub supports: Vec<Support>,
    pub rotor_matrices: RotorMatrices,
    pub full: LinearSystem,
    pub reduced: LinearSystem,
    /// Ritz basis (full DOFs x reduced DOFs), M-orthonormal.
    pub basis: DMatrix<f64>,
    /// Standstill modes kept in the basis (the rest are attachment vectors).
    pub kept_modes: usize,
}

impl SupportedRotor {
    pub fn new(
        rotor: Rotor,
        supports: Vec<Support>,
        options: ReductionOptions,
    ) -> Result<Self, FemError> {
        if supports.is_empty() {
            return Err(FemError::Geometry(
                "a supported rotor needs at least one support".into(),
            ));
        }
        if let Some(s) = supports.iter().find(|s| s.node >= rotor.node_count()) {
            return Err(FemError::Geometry(format!(
                "support on node {} outside the rotor",
                s.node
            )));
        }
        let rotor_matrices = rotor.matrices();
        let matrices = assemble(&rotor, &rotor_matrices, &supports);
        // one band form of (K, M) checks the mass and gives the reduction's modes and static
        // deflections
        let mut pencil = Pencil::new(&matrices.stiffness, &matrices.mass)?;
        if !pencil.mass_positive_definite() {
            return Err(super::system::not_positive_definite());
        }
        let (basis, kept_modes) =
            ritz_basis(&mut pencil, supports.len(), rotor.dof_count(), options)?;
        let full = LinearSystem::with_positive_mass(matrices);
        let reduced = full.project(&basis)?;
        Ok(Self {
            rotor,
            supports,
            rotor_matrices,
            full,
            reduced,
            basis,
            kept_modes,
        })
    }

    pub fn system(&self, fidelity: Fidelity) -> &LinearSystem {
        match fidelity {
            Fidelity::Reduced => &self.reduced,
            Fidelity::Full => &self.full,
        }
    }

    /// Full-DOF vector of a vector of `fidelity`'s coordinates.
    pub fn to_physical(&self, fidelity: Fidelity, q: &DVector<C64>) -> DVector<C64> {
        match fidelity {
            Fidelity::Full => q.clone(),
            Fidelity::Reduced => real_mul(&self.basis, q),
        }
    }

    /// One full DOF of a vector of `fidelity`'s coordinates (`to_physical(..)[dof]` without
    /// forming the rest).
    pub fn physical_at(&self, fidelity: Fidelity, q: &DVector<C64>, dof: usize) -> C64 {
        match fidelity {
            Fidelity::Full => q[dof],
            Fidelity::Reduced => self
                .basis
                .row(dof)
                .iter()
                .zip(q.iter())
                .map(|(&b, &x)| x * b)
                .sum(),
        }
    }

    /// `load` of a full-DOF load vector (`n` DOFs) that is zero but at `dofs`.
    pub fn point_loads(&self, fidelity: Fidelity, dofs: &[(usize, C64)], n: usize) -> DVector<C64> {
        match fidelity {
            Fidelity::Full => {
                let mut f = DVector::zeros(n);
                for &(d, a) in dofs {
                    f[d] += a;
                }
                f
            }
            Fidelity::Reduced => {
                let mut q = DVector::zeros(self.basis.ncols());
                for &(d, a) in dofs {
                    for (qi, &b) in q.iter_mut().zip(self.basis.row(d).iter()) {
                        *qi += a * b;
                    }
                }
                q
            }
        }
    }

    /// A vector in `fidelity`'s coordinates that applies the full-DOF load `f`.
    pub fn load(&self, fidelity: Fidelity, f: &DVector<C64>) -> DVector<C64> {
        match fidelity {
            Fidelity::Full => f.clone(),
            Fidelity::Reduced => real_tr_mul(&self.basis, f),
        }
    }

    /// Static deflection under a unit force at `dof` that the reduced basis cannot represent:
    /// `K^-1 e - V (V^T K V)^-1 V^T e`. Added to a reduced response to a force at `dof`, it
    /// restores the static flexibility of the modes cut off by the reduction (exact at zero
    /// frequency, accurate well below the cut-off).
    pub fn residual_flexibility(&self, dof: usize) -> Result<DVector<f64>, FemError> {
        let n = self.full.dof_count();
        let mut e = DVector::zeros(n);
        e[dof] = 1.0;
        let m = &self.full.matrices;
        let full =
            shifted_solve(&m.stiffness, &m.mass, 0.0, std::slice::from_ref(&e))?.swap_remove(0);
        let projected = self.basis.tr_mul(&e);
        let reduced = self
            .reduced
            .matrices
            .stiffness
            .clone()
            .lu()
            .solve(&projected)
            .ok_or_else(|| FemError::Numerical("reduced stiffness matrix is singular".into()))?;
        Ok(full - &self.basis * reduced)
    }

    /// Static compliance at `dof`, m/N: the deflection there under a unit static force, the
    /// mounts at their zero-frequency stiffness (every Maxwell branch relaxed). Negative or
    /// infinite when the system has lost its static stiffness (a negative spring past the
    /// stability limit).
    pub fn static_compliance_m_n(&self, dof: usize) -> Result<f64, FemError> {
        let n = self.full.dof_count();
        if dof >= n {
            return Err(FemError::Geometry(format!(
                "DOF {dof} outside the {n} of the model"
            )));
        }
        let mut solver = self.full.harmonic_solver();
        solver.factor(0.0, 0.0)?;
        let mut b = vec![C64::new(0.0, 0.0); n];
        b[dof] = C64::new(1.0, 0.0);
        solver.solve(&mut b);
        Ok(b[dof].re)
    }

    /// Index of the translation DOF of support `i`'s bearing mass.
    pub fn bearing_dof(&self, support: usize) -> usize {
        self.rotor.dof_count() + support
    }

    /// The rotor as hung free for a hammer test: bearing masses fixed to the shaft, nothing to
    /// ground (the machine is not energised).
    pub fn free_rotor(&self) -> Rotor {
        let mut rotor = self.rotor.clone();
        rotor.ground_springs.clear();
        rotor.with_point_masses(self.supports.iter().map(|s| {
            (
                s.node,
                PointMass {
                    position_m: self.rotor.node_z_m[s.node],
                    mass_kg: s.bearing_mass_kg,
                    transverse_inertia_kg_m2: 0.0,
                    polar_inertia_kg_m2: 0.0,
                },
            )
        }))
    }

    /// Potential energy of a physical shape stored in the shaft, and in the supports (balls and
    /// mounts at their instantaneous stiffness).
    pub fn energy_split(&self, physical: &DVector<C64>) -> (f64, f64) {
        let ns = self.rotor.dof_count();
        let ks = &self.rotor_matrices.stiffness;
        let mut shaft = 0.0;
        for i in 0..ns {
            for j in 0..ns {
                let k = ks[(i, j)];
                if k != 0.0 {
                    shaft += (physical[i].conj() * physical[j] * k).re;
                }
            }
        }
        let mut support = 0.0;
        for (i, s) in self.supports.iter().enumerate() {
            let u = physical[2 * s.node];
            let b = physical[ns + i];
            support += s.ball_stiffness_n_m * (u - b).norm_sqr()
                + s.mount.instantaneous_stiffness_n_m() * b.norm_sqr();
        }
        (shaft.max(0.0), support)
    }
}

fn assemble(rotor: &Rotor, rm: &RotorMatrices, supports: &[Support]) -> SystemMatrices {
    let ns = rotor.dof_count();
    let n = ns + supports.len();
    let nz: usize = supports.iter().map(|s| s.mount.branches.len()).sum();
    let pad = |a: &DMatrix<f64>| {
        let mut p = DMatrix::zeros(n, n);
        p.view_mut((0, 0), (ns, ns)).copy_from(a);
        p
    };
    let mut mass = pad(&rm.mass);
    let mut stiffness = pad(&rm.stiffness);
    let mut damping = DMatrix::zeros(n, n);
    let mut state_coupling = DMatrix::zeros(n, nz);
    let mut state_input = DMatrix::zeros(nz, n);
    let mut relaxation_per_s = DVector::zeros(nz);
    let mut z = 0;
    for (i, s) in supports.iter().enumerate() {
        let (u, b) = (2 * s.node, ns + i);
        mass[(b, b)] += s.bearing_mass_kg;
        let kb = s.ball_stiffness_n_m;
        stiffness[(u, u)] += kb;
        stiffness[(b, b)] += kb;
        stiffness[(u, b)] -= kb;
        stiffness[(b, u)] -= kb;
        stiffness[(b, b)] += s.mount.instantaneous_stiffness_n_m();
        damping[(b, b)] += s.viscous_damping_ns_m;
        for br in &s.mount.branches {
            let rate = br.relaxation_rate_per_s();
            state_coupling[(b, z)] = br.stiffness_n_m;
            state_input[(z, b)] = rate;
            relaxation_per_s[z] = rate;
            z += 1;
        }
    }
    SystemMatrices {
        mass,
        stiffness,
        gyroscopic: pad(&rm.gyroscopic),
        damping,
        hysteretic: pad(&rm.hysteretic),
        state_coupling,
        state_input,
        relaxation_per_s,
    }
}

fn ritz_basis(
    pencil: &mut Pencil<'_>,
    supports: usize,
    shaft_dofs: usize,
    options: ReductionOptions,
) -> Result<(DMatrix<f64>, usize), FemError> {
    let (k, m) = pencil.matrices();
    let n = m.nrows();
    let cut = (2.0 * std::f64::consts::PI * options.max_mode_freq_hz).powi(2);
    let modes = pencil.lowest_modes(cut, 1)?;
    let kept = modes.eigenvalues.len();
    let mut columns: Vec<DVector<f64>> = (0..kept)
        .map(|j| modes.vectors.column(j).into_owned())
        .collect();
    // attachment vectors: static deflection under a unit force at each bearing mass
    let unit_forces: Vec<DVector<f64>> = (0..supports)
        .map(|i| {
            let mut f = DVector::zeros(n);
            f[shaft_dofs + i] = 1.0;
            f
        })
        .collect();
    let mass = ColumnSpans::of(m);
    for mut x in pencil.shifted_solve(0.0, &unit_forces)? {
        // M-orthogonalise against what is kept (the columns are M-orthonormal; twice, which
        // is enough for the cancellation of a vector the modes nearly span); drop it if
        // nothing new is left
        let mut mx = mass.mul_vec(&x);
        let start = x.dot(&mx).sqrt();
        for _ in 0..2 {
            let projections: Vec<f64> = columns.iter().map(|c| c.dot(&mx)).collect();
            for (c, p) in columns.iter().zip(projections) {
                x.axpy(-p, c, 1.0);
            }
            mx = mass.mul_vec(&x);
        }
        let left = x.dot(&mx).sqrt();
        if left > 1e-8 * start {
            columns.push(x / left);
        }
    }
    let v = DMatrix::from_columns(&columns);
    // Rayleigh-Ritz: M-orthonormal Ritz vectors of the subspace
    let ritz = symmetric_generalized(&congruence(k, &v), &congruence(m, &v))?;
    Ok((v * ritz.vectors, kept))
}
