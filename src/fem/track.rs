//! Follows one eigenpair of a rotor system to a new spin speed, from a guess of its pole and
//! its shape at a nearby speed: Newton's method on the second-order problem `D(s) x = 0`
//! (Ruhe's nonlinear inverse iteration), so that a Campbell sweep that needs a few branches
//! factors a DOF-sized matrix a few times per branch instead of decomposing the whole state
//! matrix at every speed.
//!
//! The pole found is the elastic one (as `LinearSystem::eigenmodes` gives it in
//! `eigenvalue_elastic`); the rotating hysteretic damping is added to first order from the left
//! and right eigenvectors, as there: `ds = -u^H (j sgn(w - Omega) K''_r) x / (u^H D'(s) x)`.

use super::eigen::{C64, dot_h};
use super::system::{HarmonicSolver, LinearSystem, SystemMode};
use nalgebra::DVector;

/// Newton steps before a pole is given up (quadratic convergence takes 2-4 from a guess
/// extrapolated over one step of a sweep).
const MAX_STEPS: usize = 12;
/// Relative size of a Newton step after which the pole has converged: the convergence is
/// quadratic, so the pole after it is good to about the square of this (and to the rounding).
const CONVERGED: f64 = 1e-7;

/// Buffers for following poles of one system, allocated once.
pub struct PoleTracker<'a> {
    system: &'a LinearSystem,
    solver: HarmonicSolver<'a>,
    start: Vec<C64>,
    x: Vec<C64>,
    u: Vec<C64>,
    hx: Vec<C64>,
    dx: Vec<C64>,
}

impl<'a> PoleTracker<'a> {
    pub fn new(system: &'a LinearSystem) -> Self {
        let n = system.dof_count();
        let zero = C64::new(0.0, 0.0);
        Self {
            system,
            solver: system.harmonic_solver(),
            start: vec![zero; n],
            x: vec![zero; n],
            u: vec![zero; n],
            hx: vec![zero; n],
            dx: vec![zero; n],
        }
    }

    /// The eigenmode at `speed_rad_s` that Newton's method reaches from the elastic pole
    /// `guess` and the DOF shape `shape` (any scale); `None` when it does not converge (the
    /// caller then decomposes the state matrix).
    pub fn follow(&mut self, speed_rad_s: f64, guess: C64, shape: &[C64]) -> Option<SystemMode> {
        let n = self.system.dof_count();
        if shape.len() != n {
            return None;
        }
        let norm = shape.iter().map(|c| c.norm_sqr()).sum::<f64>().sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            return None;
        }
        for (s, &v) in self.start.iter_mut().zip(shape) {
            *s = v / norm;
        }
        self.x.copy_from_slice(&self.start);
        let mut pole = guess;
        let mut converged = false;
        for _ in 0..MAX_STEPS {
            if !self.solver.factor_pole(pole, speed_rad_s) {
                // the guess is a pole to the last bit: step off it, the next factors are sound
                pole += C64::new(pole.norm().max(1.0) * 1e-14, 0.0);
                continue;
            }
            self.system
                .pole_stiffness_derivative_mul(pole, speed_rad_s, &self.x, &mut self.u);
            self.solver.solve(&mut self.u);
            let cu = dot_h(&self.start, &self.u);
            let cx = dot_h(&self.start, &self.x);
            if cu.norm() == 0.0 || !cu.re.is_finite() || !cu.im.is_finite() {
                return None;
            }
            let step = cx / cu;
            for (x, &u) in self.x.iter_mut().zip(&self.u) {
                *x = u / cu;
            }
            pole -= step;
            if step.norm() <= CONVERGED * pole.norm().max(1.0) {
                converged = true;
                break;
            }
        }
        if !converged || !pole.re.is_finite() || !pole.im.is_finite() {
            return None;
        }
        // the left eigenvector: inverse iteration with the adjoint of the last factors, which
        // are of `D` at a point within a Newton step of the pole (twice: the first from the
        // start vector, the second from its result, scaled)
        self.u.copy_from_slice(&self.start);
        for _ in 0..2 {
            self.solver.solve_adjoint(&mut self.u);
            let norm = self.u.iter().map(|c| c.norm_sqr()).sum::<f64>().sqrt();
            if !(norm > 0.0 && norm.is_finite()) {
                return None;
            }
            self.u.iter_mut().for_each(|c| *c /= norm);
        }
        let shift = if pole.im == speed_rad_s {
            C64::new(0.0, 0.0)
        } else {
            let sign = (pole.im - speed_rad_s).signum();
            let h = self.system.matrices.hysteretic.as_slice();
            self.hx.iter_mut().for_each(|o| *o = C64::new(0.0, 0.0));
            for (j, &xj) in self.x.iter().enumerate() {
                for (o, &hij) in self.hx.iter_mut().zip(&h[j * n..(j + 1) * n]) {
                    *o += xj * hij;
                }
            }
            self.system
                .pole_stiffness_derivative_mul(pole, speed_rad_s, &self.x, &mut self.dx);
            let den = dot_h(&self.u, &self.dx);
            if den.norm() > 0.0 {
                -(C64::new(0.0, sign) * dot_h(&self.u, &self.hx)) / den
            } else {
                C64::new(0.0, 0.0)
            }
        };
        if !shift.re.is_finite() || !shift.im.is_finite() {
            return None;
        }
        let norm = self.x.iter().map(|c| c.norm_sqr()).sum::<f64>().sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            return None;
        }
        Some(SystemMode {
            eigenvalue: pole + shift,
            eigenvalue_elastic: pole,
            shape: DVector::from_iterator(n, self.x.iter().map(|&v| v / norm)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::supported::Fidelity;
    use crate::rig::{RPM, RigModel};

    /// Every whirl pole of the prototype at 100 krpm, followed from its standstill pole and
    /// shape, is the state matrix's pole: the same elastic and hysteretic values and shape.
    #[test]
    fn followed_poles_are_the_state_matrix_poles() {
        let cfg = crate::config::RigConfig::parse(
            crate::config::DEFAULT_CONFIG,
            std::path::Path::new("etc-prototype.toml"),
        )
        .unwrap();
        let model = RigModel::build(&cfg).unwrap();
        let sr = model.supported.as_ref().unwrap();
        let sys = sr.system(Fidelity::Reduced);
        let mut tracker = PoleTracker::new(sys);
        // small steps from standstill to 100 krpm; every branch by itself
        let speeds: Vec<f64> = (0..=40)
            .map(|i| 100e3 * RPM * f64::from(i) / 40.0)
            .collect();
        let start = sys.eigenmodes(0.0).unwrap();
        let reference = sys.eigenmodes(speeds[40]).unwrap();
        let mut followed = 0;
        for m0 in start.iter().filter(|m| m.damping_ratio() < 0.9) {
            let (mut pole, mut shape) = (m0.eigenvalue_elastic, m0.shape.clone());
            let mut last = None;
            for &w in &speeds[1..] {
                let m = tracker
                    .follow(w, pole, shape.as_slice())
                    .expect("Newton converges over a small speed step");
                pole = m.eigenvalue_elastic;
                shape = m.shape.clone();
                last = Some(m);
            }
            let m = last.unwrap();
            let best = reference
                .iter()
                .min_by(|a, b| {
                    (a.eigenvalue_elastic - pole)
                        .norm()
                        .total_cmp(&(b.eigenvalue_elastic - pole).norm())
                })
                .unwrap();
            let scale = best.eigenvalue_elastic.norm();
            assert!(
                (best.eigenvalue_elastic - m.eigenvalue_elastic).norm() < 1e-9 * scale,
                "elastic {} against {}",
                m.eigenvalue_elastic,
                best.eigenvalue_elastic
            );
            assert!(
                (best.eigenvalue - m.eigenvalue).norm() < 1e-8 * scale,
                "with hysteresis {} against {}",
                m.eigenvalue,
                best.eigenvalue
            );
            let mac = crate::fem::system::mac(&best.shape, &m.shape);
            assert!(mac > 1.0 - 1e-9, "MAC {mac}");
            followed += 1;
        }
        assert!(followed >= 20, "{followed} whirl poles");
    }
}
