//! Free-free modes of a rotor hung on soft elastics, and its predicted accelerance between any
//! two points.
//!
//! The modes are those of the undamped real problem `K x = w^2 M x`. Hysteretic damping enters
//! each mode as a modal loss factor `eta_r = x_r^T K'' x_r / w_r^2`, exact when every material
//! shares one loss factor (the seed's 1e-3) and the usual approximation otherwise. The FRF is
//! the modal sum over every mode, the two rigid-body modes included (they give the mass line
//! of the accelerance), so it is exact for the model at every frequency.

use super::FemError;
use super::eigen::{C64, symmetric_generalized};
use super::rotor::Rotor;
use nalgebra::DMatrix;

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
}

impl FreeFreeModes {
    pub fn of(rotor: &Rotor) -> Result<Self, FemError> {
        let m = rotor.matrices();
        let modes = symmetric_generalized(&m.stiffness, &m.mass)?;
        let freqs_hz: Vec<f64> = modes
            .eigenvalues
            .iter()
            .map(|&mu| mu.max(0.0).sqrt() / (2.0 * std::f64::consts::PI))
            .collect();
        let rigid_count = freqs_hz.iter().take_while(|&&f| f < RIGID_FREQ_HZ).count();
        let modal_loss_factors = (0..freqs_hz.len())
            .map(|r| {
                if r < rigid_count {
                    return 0.0;
                }
                let x = modes.vectors.column(r);
                (x.transpose() * &m.hysteretic * x)[(0, 0)] / modes.eigenvalues[r]
            })
            .collect();
        Ok(Self {
            freqs_hz,
            shapes: modes.vectors,
            modal_loss_factors,
            rigid_count,
        })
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
        freqs_hz
            .iter()
            .map(|&f| {
                let w2 = (2.0 * std::f64::consts::PI * f).powi(2);
                (0..self.freqs_hz.len())
                    .map(|r| {
                        let pp = self.shapes[(response_dof, r)] * self.shapes[(excitation_dof, r)];
                        if r < self.rigid_count {
                            return C64::new(pp, 0.0);
                        }
                        let wr2 = (2.0 * std::f64::consts::PI * self.freqs_hz[r]).powi(2);
                        let den = C64::new(wr2 - w2, wr2 * self.modal_loss_factors[r] * f.signum());
                        C64::new(-w2 * pp, 0.0) / den
                    })
                    .sum()
            })
            .collect()
    }
}
