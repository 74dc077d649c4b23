//! Forced responses of the supported rotor: unbalance response over a speed range, and
//! receptance between two shaft points at a given speed.
//!
//! Both solve the dynamic stiffness of `system` (mount states condensed exactly, so the mounts
//! act with their frequency-dependent complex stiffness). Unbalance forces rotate with the
//! shaft, `f = Omega^2 U e^{j alpha}` on the translation of the unbalance plane's node.

use super::FemError;
use super::eigen::C64;
use super::supported::{Fidelity, SupportedRotor};
use super::system::HarmonicSolver;
use nalgebra::DVector;

/// A point unbalance: amount `U = m e` at a node, at an angle on the rotor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unbalance {
    pub node: usize,
    pub amount_kg_m: f64,
    pub phase_rad: f64,
}

/// Unbalance response at each speed of a sweep.
#[derive(Clone, Debug)]
pub struct UnbalanceResponse {
    pub speeds_rad_s: Vec<f64>,
    /// Complex shaft displacement amplitude at every node, per speed (m).
    pub shaft_displacement_m: Vec<Vec<C64>>,
    /// Force transmitted to the case by each support's mount, per speed (N).
    pub transmitted_force_n: Vec<Vec<C64>>,
}

impl UnbalanceResponse {
    pub fn compute(
        model: &SupportedRotor,
        fidelity: Fidelity,
        unbalance: &[Unbalance],
        speeds_rad_s: &[f64],
    ) -> Result<Self, FemError> {
        let mut solver = model.system(fidelity).harmonic_solver();
        let n_full = model.full.dof_count();
        let nodes = model.rotor.node_count();
        let mut shaft_displacement_m = Vec::with_capacity(speeds_rad_s.len());
        let mut transmitted_force_n = Vec::with_capacity(speeds_rad_s.len());
        for &w in speeds_rad_s {
            let mut f = DVector::<C64>::zeros(n_full);
            for u in unbalance {
                f[2 * u.node] += C64::from_polar(w * w * u.amount_kg_m, u.phase_rad);
            }
            let q = if w == 0.0 {
                DVector::zeros(n_full)
            } else {
                solver.factor(w, w)?;
                let mut x = model.load(fidelity, &f);
                solver.solve(x.as_mut_slice());
                model.to_physical(fidelity, &x)
            };
            shaft_displacement_m.push((0..nodes).map(|i| q[2 * i]).collect());
            transmitted_force_n.push(
                model
                    .supports
                    .iter()
                    .enumerate()
                    .map(|(i, s)| s.mount_stiffness(C64::new(0.0, w)) * q[model.bearing_dof(i)])
                    .collect(),
            );
        }
        Ok(Self {
            speeds_rad_s: speeds_rad_s.to_vec(),
            shaft_displacement_m,
            transmitted_force_n,
        })
    }

    /// Largest shaft displacement amplitude: `(amplitude m, speed index, node)`.
    pub fn peak(&self) -> (f64, usize, usize) {
        let mut best = (0.0, 0, 0);
        for (k, row) in self.shaft_displacement_m.iter().enumerate() {
            for (node, u) in row.iter().enumerate() {
                if u.norm() > best.0 {
                    best = (u.norm(), k, node);
                }
            }
        }
        best
    }
}

/// Receptance (m/N) at the translation of `response_node` for a force at `excitation_node`,
/// at spin speed `speed_rad_s`, for each frequency (negative frequencies: backward whirl). On the
/// reduced model the residual flexibility of the cut-off modes is added.
pub fn receptance(
    model: &SupportedRotor,
    fidelity: Fidelity,
    speed_rad_s: f64,
    response_node: usize,
    excitation_node: usize,
    freqs_hz: &[f64],
) -> Result<Vec<C64>, FemError> {
    let mut solver = model.system(fidelity).harmonic_solver();
    let mut f = DVector::<C64>::zeros(model.full.dof_count());
    f[2 * excitation_node] = C64::new(1.0, 0.0);
    let load = model.load(fidelity, &f);
    let residual = match fidelity {
        Fidelity::Reduced => model.residual_flexibility(2 * excitation_node)?[2 * response_node],
        Fidelity::Full => 0.0,
    };
    freqs_hz
        .iter()
        .map(|&hz| {
            let w = 2.0 * std::f64::consts::PI * hz;
            solver.factor(w, speed_rad_s)?;
            let mut x = load.clone();
            solver.solve(x.as_mut_slice());
            Ok(model.physical_at(fidelity, &x, 2 * response_node) + residual)
        })
        .collect()
}

/// Total force that the mounts pass to the case (N, complex amplitude), for each load set
/// (node, complex amplitude in N on its translation) whirling at `freq_rad_s` (negative:
/// backward) while the shaft spins at `speed_rad_s`. The dynamic stiffness is factored once
/// in `solver` (of `model.system(fidelity)`, reused over a sweep), and only the bearing
/// coordinates of each response are formed.
pub fn transmitted_forces(
    solver: &mut HarmonicSolver<'_>,
    model: &SupportedRotor,
    fidelity: Fidelity,
    load_sets: &[&[(usize, C64)]],
    freq_rad_s: f64,
    speed_rad_s: f64,
) -> Result<Vec<C64>, FemError> {
    let n = model.full.dof_count();
    solver.factor(freq_rad_s, speed_rad_s)?;
    let mounts: Vec<(usize, C64)> = model
        .supports
        .iter()
        .enumerate()
        .map(|(i, s)| {
            (
                model.bearing_dof(i),
                s.mount_stiffness(C64::new(0.0, freq_rad_s)),
            )
        })
        .collect();
    load_sets
        .iter()
        .map(|loads| {
            let dofs: Vec<(usize, C64)> = loads.iter().map(|&(node, a)| (2 * node, a)).collect();
            let mut x = model.point_loads(fidelity, &dofs, n);
            solver.solve(x.as_mut_slice());
            Ok(mounts
                .iter()
                .map(|&(dof, k)| k * model.physical_at(fidelity, &x, dof))
                .sum())
        })
        .collect()
}
