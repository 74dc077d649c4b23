//! Free-free modes of a rotor hung on soft elastics, and its predicted accelerance between any
//! two points.
//!
//! The modes are those of the undamped real problem `K x = w^2 M x`. Hysteretic damping enters
//! each mode as a modal loss factor `eta_r = x_r^T K'' x_r / w_r^2`, exact when every material
//! shares one loss factor (the seed's 1e-3) and the usual approximation otherwise. The FRF is
//! the modal sum over every mode, the two rigid-body modes included (they give the mass line
//! of the accelerance), so it is exact for the model at every frequency.
//!
//! `up_to` keeps the modes below a frequency only (the band solver finds them in a tenth of
//! the time) and stands in for the rest with their static flexibility at the DOFs asked for,
//! the residual `R = sum_{r cut} x_r x_r^T / w_r^2`, its columns taken from `(K + s M)^-1`
//! less the kept modes' part
//! (`s` a thousandth of the first flexible mode's `w^2`, so `R` is off by less than
//! `s / w_cut^2`). Below a quarter of the cut-off the FRF then differs from the complete sum
//! by under 1e-4 of its size.

use super::FemError;
use super::banded::Pencil;
use super::eigen::{C64, SymmetricModes, symmetric_generalized};
use super::products::ColumnSpans;
use super::rotor::Rotor;
use nalgebra::{DMatrix, DVector};

/// Modes slower than this are rigid-body modes of the free rotor.
const RIGID_FREQ_HZ: f64 = 1.0;

/// The modal model of a free rotor.
#[derive(Clone, Debug)]
pub struct FreeFreeModes {
    /// Natural frequency of every mode, rigid ones (about 0) first, ascending.
    pub freqs_hz: Vec<f64>,
    /// M-orthonormal mode shapes as columns.
    pub shapes: DMatrix<f64>,
    pub modal_loss_factors: Vec<f64>,
    pub rigid_count: usize,
    /// Static flexibility of the modes left out (m/N): its column at each DOF asked for;
    /// `None` when every mode is kept.
    pub residual_flexibility: Option<Vec<(usize, DVector<f64>)>>,
}

impl FreeFreeModes {
    /// Every mode of the rotor.
    pub fn of(rotor: &Rotor) -> Result<Self, FemError> {
        let m = rotor.matrices();
        let modes = symmetric_generalized(&m.stiffness, &m.mass)?;
        Ok(Self::from_modes(&m, modes, None))
    }

    /// The modes up to `max_freq_hz`, and the residual flexibility of the others at
    /// `residual_dofs` (the DOFs the FRFs asked of it excite or respond at).
    pub fn up_to(
        rotor: &Rotor,
        max_freq_hz: f64,
        residual_dofs: &[usize],
    ) -> Result<Self, FemError> {
        let m = rotor.matrices();
        let cut = (2.0 * std::f64::consts::PI * max_freq_hz).powi(2);
        let mut pencil = Pencil::new(&m.stiffness, &m.mass)?;
        let modes = pencil.lowest_modes(cut, 0)?;
        if modes.eigenvalues.len() == m.mass.nrows() {
            return Ok(Self::from_modes(&m, modes, None));
        }
        let rigid_mu = (2.0 * std::f64::consts::PI * RIGID_FREQ_HZ).powi(2);
        let first_flexible = modes
            .eigenvalues
            .iter()
            .copied()
            .find(|&mu| mu > rigid_mu)
            .unwrap_or(cut);
        let shift = 1e-3 * first_flexible;
        let n = m.mass.nrows();
        let units: Vec<DVector<f64>> = residual_dofs
            .iter()
            .map(|&d| DVector::from_fn(n, |i, _| f64::from(i == d)))
            .collect();
        let mut columns = pencil.shifted_solve(-shift, &units)?;
        for (col, &d) in columns.iter_mut().zip(residual_dofs) {
            for (r, &mu) in modes.eigenvalues.iter().enumerate() {
                let x = modes.vectors.column(r);
                col.axpy(-x[d] / (mu + shift), &x, 1.0);
            }
        }
        let residual = residual_dofs.iter().copied().zip(columns).collect();
        Ok(Self::from_modes(&m, modes, Some(residual)))
    }

    fn from_modes(
        m: &super::rotor::RotorMatrices,
        modes: SymmetricModes,
        residual_flexibility: Option<Vec<(usize, DVector<f64>)>>,
    ) -> Self {
        let freqs_hz: Vec<f64> = modes
            .eigenvalues
            .iter()
            .map(|&mu| mu.max(0.0).sqrt() / (2.0 * std::f64::consts::PI))
            .collect();
        let rigid_count = freqs_hz.iter().take_while(|&&f| f < RIGID_FREQ_HZ).count();
        let hysteretic = ColumnSpans::of(&m.hysteretic);
        let modal_loss_factors = (0..freqs_hz.len())
            .map(|r| {
                if r < rigid_count {
                    return 0.0;
                }
                let x = modes.vectors.column(r).into_owned();
                x.dot(&hysteretic.mul_vec(&x)) / modes.eigenvalues[r]
            })
            .collect();
        Self {
            freqs_hz,
            shapes: modes.vectors,
            modal_loss_factors,
            rigid_count,
            residual_flexibility,
        }
    }

    /// The left-out modes' static flexibility between two DOFs, m/N: 0 when none is left
    /// out, NaN when neither DOF was asked for in `up_to` (it is symmetric: either one's
    /// column holds it, and with both their mean stands).
    pub fn residual(&self, response_dof: usize, excitation_dof: usize) -> f64 {
        let Some(columns) = &self.residual_flexibility else {
            return 0.0;
        };
        let at =
            |col: usize, row: usize| columns.iter().find(|(d, _)| *d == col).map(|(_, c)| c[row]);
        match (
            at(excitation_dof, response_dof),
            at(response_dof, excitation_dof),
        ) {
            (Some(a), Some(b)) => 0.5 * (a + b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => f64::NAN,
        }
    }

    /// Natural frequencies of the flexible modes, ascending.
    pub fn elastic_freqs_hz(&self) -> &[f64] {
        &self.freqs_hz[self.rigid_count..]
    }

    /// Flexible modes up to `max_hz`.
    pub fn elastic_freqs_below(&self, max_hz: f64) -> Vec<f64> {
        self.elastic_freqs_hz()
            .iter()
            .copied()
            .filter(|&f| f <= max_hz)
            .collect()
    }

    /// Accelerance (m/s^2 per N) at `response_dof` for a force at `excitation_dof`.
    pub fn accelerance(
        &self,
        response_dof: usize,
        excitation_dof: usize,
        freqs_hz: &[f64],
    ) -> Vec<C64> {
        let residual = self.residual(response_dof, excitation_dof);
        freqs_hz
            .iter()
            .map(|&f| {
                let w2 = (2.0 * std::f64::consts::PI * f).powi(2);
                C64::new(-w2 * residual, 0.0)
                    + (0..self.freqs_hz.len())
                        .map(|r| {
                            let pp =
                                self.shapes[(response_dof, r)] * self.shapes[(excitation_dof, r)];
                            if r < self.rigid_count {
                                return C64::new(pp, 0.0);
                            }
                            let wr2 = (2.0 * std::f64::consts::PI * self.freqs_hz[r]).powi(2);
                            let den =
                                C64::new(wr2 - w2, wr2 * self.modal_loss_factors[r] * f.signum());
                            C64::new(-w2 * pp, 0.0) / den
                        })
                        .sum::<C64>()
            })
            .collect()
    }
}
