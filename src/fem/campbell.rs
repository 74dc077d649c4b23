//! Campbell diagram of a supported rotor: whirl branches against spin speed, followed by
//! eigenvector continuity; critical speeds where a branch meets the 1X line; mode kinds.
//!
//! From one speed to the next, modes are paired by an optimal assignment on the modal
//! assurance criterion of their shapes (with the velocity direction, so that the forward and
//! backward whirl of one shape never swap), not by sorting frequencies: branches may cross.
//! A critical speed is a root of `|w(Omega)| - Omega` on a branch, bracketed on the sweep and
//! refined by regula falsi with fresh eigen-solves. At a critical speed the whirl is
//! synchronous, so the rotor's hysteretic damping does not act there (see `system`).

use super::FemError;
use super::eigen::C64;
use super::supported::{Fidelity, SupportedRotor};
use super::system::{SystemMode, damping_ratio, mac};
use super::track::PoleTracker;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use std::fmt;

/// Above this damping ratio a root is a mount relaxation, not a whirl mode.
const RELAXATION_DAMPING_RATIO: f64 = 0.9;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Whirl {
    Forward,
    Backward,
}

impl fmt::Display for Whirl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Whirl::Forward => "forward",
            Whirl::Backward => "backward",
        })
    }
}

/// What a mode mostly does, judged from its shape at standstill.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModeKind {
    /// Rigid rotor translating on its supports (bearings in phase).
    Cylindrical,
    /// Rigid rotor rocking on its supports (bearings in opposition).
    Conical,
    /// Rigid-body mode on a single support.
    Rigid,
    /// Shaft bending, numbered from the lowest.
    Bending(u32),
    /// The bearing masses moving between balls and mounts.
    Bearing,
    /// Overdamped relaxation of the mount states.
    Relaxation,
}

impl ModeKind {
    pub fn is_flexural(self) -> bool {
        matches!(self, ModeKind::Bending(_))
    }
}

impl fmt::Display for ModeKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModeKind::Cylindrical => f.write_str("cylindrical"),
            ModeKind::Conical => f.write_str("conical"),
            ModeKind::Rigid => f.write_str("rigid"),
            ModeKind::Bending(n) => {
                let suffix = match n % 10 {
                    1 if n % 100 != 11 => "st",
                    2 if n % 100 != 12 => "nd",
                    3 if n % 100 != 13 => "rd",
                    _ => "th",
                };
                write!(f, "{n}{suffix} bending")
            }
            ModeKind::Bearing => f.write_str("bearing"),
            ModeKind::Relaxation => f.write_str("mount relaxation"),
        }
    }
}

impl Serialize for ModeKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// One mode followed over the speed sweep.
#[derive(Clone, Debug)]
pub struct Branch {
    pub whirl: Whirl,
    pub kind: ModeKind,
    /// Pole at every speed of the sweep, rotating hysteretic damping included.
    pub eigenvalues: Vec<C64>,
    /// Pole without rotating hysteretic damping (synchronous value).
    pub elastic: Vec<C64>,
    tracking: Vec<DVector<C64>>,
}

impl Branch {
    pub fn freq_hz(&self) -> Vec<f64> {
        self.eigenvalues
            .iter()
            .map(|s| s.im / (2.0 * std::f64::consts::PI))
            .collect()
    }
    pub fn damping_ratios(&self) -> Vec<f64> {
        self.eigenvalues.iter().map(|&s| damping_ratio(s)).collect()
    }
    pub fn is_whirl(&self) -> bool {
        self.kind != ModeKind::Relaxation
    }
}

/// The Campbell diagram.
#[derive(Clone, Debug)]
pub struct Campbell {
    pub speeds_rad_s: Vec<f64>,
    pub branches: Vec<Branch>,
    pub fidelity: Fidelity,
}

/// One crossing of a whirl branch with the 1X line.
#[derive(Clone, Debug, PartialEq)]
pub struct CriticalSpeed {
    pub speed_rad_s: f64,
    pub whirl: Whirl,
    pub kind: ModeKind,
    pub branch: usize,
    /// Synchronous pole at the crossing.
    pub eigenvalue: C64,
    pub damping_ratio: f64,
}

impl CriticalSpeed {
    pub fn speed_rpm(&self) -> f64 {
        self.speed_rad_s * 60.0 / (2.0 * std::f64::consts::PI)
    }
    pub fn stable(&self) -> bool {
        self.eigenvalue.re < 0.0
    }
}

impl Campbell {
    /// Sweeps `speeds_rad_s` (ascending, starting at standstill for the mode kinds).
    pub fn sweep(
        model: &SupportedRotor,
        fidelity: Fidelity,
        speeds_rad_s: &[f64],
    ) -> Result<Self, FemError> {
        let sys = model.system(fidelity);
        let mut branches = standstill_branches(model, fidelity, speeds_rad_s, |_| true)?;
        for &speed in &speeds_rad_s[1..] {
            let modes = sys.eigenmodes(speed)?;
            let vectors: Vec<DVector<C64>> =
                modes.iter().map(SystemMode::tracking_vector).collect();
            // tracking vectors are unit vectors: their MAC matrix is |P^H V|^2
            let previous: Vec<DVector<C64>> = branches
                .iter()
                .map(|b| {
                    b.tracking
                        .last()
                        .cloned()
                        .unwrap_or_else(|| vectors[0].clone())
                })
                .collect();
            let overlap =
                DMatrix::from_columns(&previous).adjoint() * DMatrix::from_columns(&vectors);
            let cost = DMatrix::from_fn(branches.len(), modes.len(), |b, k| {
                pairing_cost(&branches[b], &modes[k], overlap[(b, k)].norm_sqr())
            });
            let assignment = min_cost_assignment(&cost);
            for (b, &k) in assignment.iter().enumerate() {
                let branch = &mut branches[b];
                branch.eigenvalues.push(modes[k].eigenvalue);
                branch.elastic.push(modes[k].eigenvalue_elastic);
                branch.tracking.push(vectors[k].clone());
            }
        }
        Ok(Self {
            speeds_rad_s: speeds_rad_s.to_vec(),
            branches,
            fidelity,
        })
    }

    /// The whirl branches that a Campbell diagram to `max_freq_hz` and its critical speeds
    /// need, each followed from speed to speed by Newton's method (`track`) instead of a
    /// decomposition of the whole state matrix at every speed: the branches whose standstill
    /// frequency is at most `TRACK_MARGIN` times `max(max_freq_hz, top speed)`. The others and
    /// the mount relaxation poles are left out. Checked against full decompositions half way
    /// and at the end of the sweep: every followed pole must be one of the state matrix's, and
    /// no pole left out may have come down to `max(max_freq_hz, top speed)`; where a check or a
    /// Newton solve fails, or two branches meet in one pole, the whole sweep is made by
    /// `sweep` instead. The same branches and poles as `sweep` to about 1e-10 (a test holds
    /// the two together), about nine times faster on the prototype.
    pub fn sweep_tracked(
        model: &SupportedRotor,
        fidelity: Fidelity,
        speeds_rad_s: &[f64],
        max_freq_hz: f64,
    ) -> Result<Self, FemError> {
        match Self::try_tracked(model, fidelity, speeds_rad_s, max_freq_hz)? {
            Some(c) => Ok(c),
            None => {
                tracing::debug!("a followed branch failed a check: full Campbell sweep");
                Self::sweep(model, fidelity, speeds_rad_s)
            }
        }
    }

    fn try_tracked(
        model: &SupportedRotor,
        fidelity: Fidelity,
        speeds_rad_s: &[f64],
        max_freq_hz: f64,
    ) -> Result<Option<Self>, FemError> {
        let sys = model.system(fidelity);
        let top_hz = speeds_rad_s.iter().copied().fold(0.0, f64::max) / TAU;
        let limit_hz = max_freq_hz.max(top_hz);
        let mut branches = standstill_branches(model, fidelity, speeds_rad_s, |m| {
            damping_ratio(m.eigenvalue) <= RELAXATION_DAMPING_RATIO
                && m.eigenvalue_elastic.im.abs() / TAU <= TRACK_MARGIN * limit_hz
        })?;
        let n = speeds_rad_s.len();
        // each branch followed on its own (the branches split over the cores: each follow
        // depends only on its branch, so the result is the same on any number of threads),
        // then the checks that need every branch at a speed
        let threads = std::thread::available_parallelism()
            .map_or(1, |t| t.get())
            .clamp(1, branches.len().max(1));
        let per_thread = branches.len().div_ceil(threads).max(1);
        // the speeds where the followed poles are checked against full decompositions, which
        // need nothing of the following: they are made beside it
        let mut check_at = vec![n / 2, n - 1];
        check_at.dedup();
        check_at.retain(|&i| i >= 1);
        let (followed, mut full): (Vec<Option<Followed>>, Vec<_>) = std::thread::scope(|scope| {
            let solves: Vec<_> = check_at
                .iter()
                .map(|&i| scope.spawn(move || sys.eigenmodes(speeds_rad_s[i])))
                .collect();
            let handles: Vec<_> = branches
                .chunks(per_thread)
                .map(|part| scope.spawn(move || follow_branches(sys, part, speeds_rad_s)))
                .collect();
            let followed = handles
                .into_iter()
                .flat_map(|h| match h.join() {
                    Ok(part) => part,
                    Err(_) => vec![None],
                })
                .collect();
            let full = solves
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
                .collect();
            (followed, full)
        });
        let Some(followed) = followed.into_iter().collect::<Option<Vec<_>>>() else {
            return Ok(None);
        };
        for i in 1..n {
            // two branches that reached one pole have lost one of theirs
            for (a, fa) in followed.iter().enumerate() {
                let ma = &fa[i - 1].0;
                for fb in &followed[a + 1..] {
                    let mb = &fb[i - 1].0;
                    let scale = ma.eigenvalue_elastic.norm().max(1.0);
                    if (ma.eigenvalue_elastic - mb.eigenvalue_elastic).norm() < 1e-7 * scale {
                        return Ok(None);
                    }
                }
            }
            if let Some(k) = check_at.iter().position(|&c| c == i) {
                let modes: Vec<(SystemMode, DVector<C64>)> =
                    followed.iter().map(|b| b[i - 1].clone()).collect();
                let solved = std::mem::replace(&mut full[k], Ok(Vec::new()))?;
                if !agrees_with_full_solve(&solved, &modes, limit_hz) {
                    return Ok(None);
                }
            }
        }
        for (b, steps) in branches.iter_mut().zip(followed) {
            for (m, v) in steps {
                b.eigenvalues.push(m.eigenvalue);
                b.elastic.push(m.eigenvalue_elastic);
                b.tracking.push(v);
            }
        }
        Ok(Some(Self {
            speeds_rad_s: speeds_rad_s.to_vec(),
            branches,
            fidelity,
        }))
    }

    /// Whirl branches whose frequency stays at or below `max_freq_hz` somewhere in the sweep,
    /// by ascending standstill frequency.
    pub fn whirl_branches(&self, max_freq_hz: f64) -> Vec<(usize, &Branch)> {
        let mut v: Vec<(usize, &Branch)> = self
            .branches
            .iter()
            .enumerate()
            .filter(|(_, b)| b.is_whirl() && b.freq_hz().iter().any(|f| f.abs() <= max_freq_hz))
            .collect();
        v.sort_by(|a, b| {
            a.1.eigenvalues[0]
                .im
                .abs()
                .total_cmp(&b.1.eigenvalues[0].im.abs())
                .then(a.1.whirl.cmp_key().cmp(&b.1.whirl.cmp_key()))
        });
        v
    }

    /// Largest real part of any whirl pole over the sweep (negative: stable everywhere).
    pub fn max_real_part(&self) -> f64 {
        self.branches
            .iter()
            .filter(|b| b.is_whirl())
            .flat_map(|b| b.eigenvalues.iter().map(|s| s.re))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Critical speeds of the whirl branches inside the sweep, ascending.
    pub fn critical_speeds(&self, model: &SupportedRotor) -> Result<Vec<CriticalSpeed>, FemError> {
        let sys = model.system(self.fidelity);
        let dofs = sys.dof_count();
        let mut tracker = PoleTracker::new(sys);
        let mut out = Vec::new();
        for (index, branch) in self.branches.iter().enumerate() {
            if !branch.is_whirl() {
                continue;
            }
            let g = |s: C64, speed: f64| match branch.whirl {
                Whirl::Forward => s.im - speed,
                Whirl::Backward => -s.im - speed,
            };
            for k in 0..self.speeds_rad_s.len().saturating_sub(1) {
                let (wa, wb) = (self.speeds_rad_s[k], self.speeds_rad_s[k + 1]);
                let (ga, gb) = (g(branch.elastic[k], wa), g(branch.elastic[k + 1], wb));
                if !(ga > 0.0 && gb <= 0.0) {
                    continue;
                }
                let mut reference = branch.tracking[k].clone();
                let mut pole = branch.elastic[k];
                let mut eval = |speed: f64| -> Result<(f64, C64), FemError> {
                    // Newton from the last pole and shape; the full solve where it fails
                    let shape = reference.rows(dofs, dofs).into_owned();
                    if let Some(m) = tracker.follow(speed, pole, shape.as_slice()) {
                        let v = m.tracking_vector();
                        if mac(&v, &reference) >= MIN_STEP_MAC {
                            reference = v;
                            pole = m.eigenvalue_elastic;
                            return Ok((g(pole, speed), pole));
                        }
                    }
                    let modes = sys.eigenmodes(speed)?;
                    let best = modes
                        .iter()
                        .max_by(|a, b| {
                            mac(&a.tracking_vector(), &reference)
                                .total_cmp(&mac(&b.tracking_vector(), &reference))
                        })
                        .ok_or_else(|| FemError::Numerical("no modes".into()))?;
                    reference = best.tracking_vector();
                    pole = best.eigenvalue_elastic;
                    Ok((g(pole, speed), pole))
                };
                let (speed, pole) = regula_falsi(
                    &mut eval,
                    (wa, ga, branch.elastic[k]),
                    (wb, gb, branch.elastic[k + 1]),
                )?;
                out.push(CriticalSpeed {
                    speed_rad_s: speed,
                    whirl: branch.whirl,
                    kind: branch.kind,
                    branch: index,
                    eigenvalue: pole,
                    damping_ratio: damping_ratio(pole),
                });
            }
        }
        out.sort_by(|a, b| a.speed_rad_s.total_cmp(&b.speed_rad_s));
        Ok(out)
    }
}

impl Whirl {
    fn cmp_key(self) -> u8 {
        match self {
            Whirl::Backward => 0,
            Whirl::Forward => 1,
        }
    }
}

/// Branches followed only if their standstill frequency is at most this multiple of the
/// highest frequency the sweep reports (its `max_freq_hz` or its top speed).
const TRACK_MARGIN: f64 = 1.25;
/// Least MAC of a followed mode with its shape at the previous speed.
const MIN_STEP_MAC: f64 = 0.5;
const TAU: f64 = std::f64::consts::TAU;

/// The branches at the sweep's first speed, one per pole of the state matrix that `keep`
/// keeps, classified (the bending modes numbered among the kept ones, from the lowest).
fn standstill_branches(
    model: &SupportedRotor,
    fidelity: Fidelity,
    speeds_rad_s: &[f64],
    keep: impl Fn(&SystemMode) -> bool,
) -> Result<Vec<Branch>, FemError> {
    let first_speed = speeds_rad_s
        .first()
        .copied()
        .ok_or_else(|| FemError::Numerical("a Campbell sweep needs at least one speed".into()))?;
    let first = model.system(fidelity).eigenmodes(first_speed)?;
    let mut branches: Vec<Branch> = first
        .iter()
        .filter(|m| keep(m))
        .map(|m| Branch {
            whirl: if m.eigenvalue.im >= 0.0 {
                Whirl::Forward
            } else {
                Whirl::Backward
            },
            kind: classify(model, fidelity, m),
            eigenvalues: vec![m.eigenvalue],
            elastic: vec![m.eigenvalue_elastic],
            tracking: vec![m.tracking_vector()],
        })
        .collect();
    number_bending_modes(&mut branches);
    Ok(branches)
}

/// A branch followed: its mode and tracking vector at each speed after the first.
type Followed = Vec<(SystemMode, DVector<C64>)>;

/// `branches` followed from their standstill poles over `speeds_rad_s[1..]`: per branch, its
/// mode and tracking vector at each of those speeds; `None` for a branch whose Newton solve
/// failed or whose shape jumped (MAC under `MIN_STEP_MAC`) at a step.
fn follow_branches(
    sys: &super::system::LinearSystem,
    branches: &[Branch],
    speeds_rad_s: &[f64],
) -> Vec<Option<Followed>> {
    let mut tracker = PoleTracker::new(sys);
    let dofs = sys.dof_count();
    branches
        .iter()
        .map(|b| {
            let mut elastic = b.elastic.clone();
            let mut last = b.tracking.last()?.clone();
            let mut steps = Vec::with_capacity(speeds_rad_s.len().saturating_sub(1));
            for (i, &speed) in speeds_rad_s.iter().enumerate().skip(1) {
                let guess = extrapolate(&elastic, &speeds_rad_s[..i], speed);
                let shape = last.rows(dofs, dofs).into_owned();
                let m = tracker.follow(speed, guess, shape.as_slice())?;
                let v = m.tracking_vector();
                if mac(&v, &last) < MIN_STEP_MAC {
                    return None;
                }
                elastic.push(m.eigenvalue_elastic);
                last = v.clone();
                steps.push((m, v));
            }
            Some(steps)
        })
        .collect()
}

/// The pole at `speed` extrapolated from the last three of `poles` (at `speeds`) by the
/// parabola through them (Newton's divided differences), or the line through two.
fn extrapolate(poles: &[C64], speeds: &[f64], speed: f64) -> C64 {
    match (poles, speeds) {
        ([.., a, b, c], [.., sa, sb, sc]) if sa < sb && sb < sc => {
            let ab = (*b - *a) / (sb - sa);
            let bc = (*c - *b) / (sc - sb);
            let abc = (bc - ab) / (sc - sa);
            *c + bc * (speed - sc) + abc * (speed - sc) * (speed - sb)
        }
        ([.., a, b], [.., sa, sb]) if sb > sa => *b + (*b - *a) * ((speed - sb) / (sb - sa)),
        ([.., b], _) => *b,
        _ => C64::new(0.0, 0.0),
    }
}

/// Whether the followed `modes` at a speed are poles of the full state matrix there (`full`,
/// its decomposition), and no whirl pole of it that was not followed has come to `limit_hz`.
fn agrees_with_full_solve(
    full: &[SystemMode],
    modes: &[(SystemMode, DVector<C64>)],
    limit_hz: f64,
) -> bool {
    let mut matched = vec![false; full.len()];
    for (m, _) in modes {
        let s = m.eigenvalue_elastic;
        let nearest = full
            .iter()
            .enumerate()
            .min_by(|a, b| {
                (a.1.eigenvalue_elastic - s)
                    .norm()
                    .total_cmp(&(b.1.eigenvalue_elastic - s).norm())
            })
            .filter(|(_, f)| (f.eigenvalue_elastic - s).norm() <= 1e-7 * s.norm().max(1.0));
        match nearest {
            Some((k, _)) if !matched[k] => matched[k] = true,
            _ => return false,
        }
    }
    full.iter().zip(&matched).all(|(f, &m)| {
        m || damping_ratio(f.eigenvalue) > RELAXATION_DAMPING_RATIO
            || f.eigenvalue.im.abs() / TAU > limit_hz
    })
}

/// Illinois regula falsi on a bracket `(speed, g, pole)` with `g(a) > 0 >= g(b)`.
fn regula_falsi(
    eval: &mut dyn FnMut(f64) -> Result<(f64, C64), FemError>,
    mut a: (f64, f64, C64),
    mut b: (f64, f64, C64),
) -> Result<(f64, C64), FemError> {
    let tol = 1e-9 * b.0.max(1.0);
    let mut side = 0i8;
    for _ in 0..60 {
        if (b.0 - a.0).abs() < tol {
            break;
        }
        let x = (a.0 * b.1 - b.0 * a.1) / (b.1 - a.1);
        let (gx, pole) = eval(x)?;
        if gx.abs() < 1e-10 * x.max(1.0) {
            return Ok((x, pole));
        }
        if gx > 0.0 {
            a = (x, gx, pole);
            if side == 1 {
                b.1 *= 0.5;
            }
            side = 1;
        } else {
            b = (x, gx, pole);
            if side == -1 {
                a.1 *= 0.5;
            }
            side = -1;
        }
    }
    let (x, pole) = if a.1.abs() < b.1.abs() {
        (a.0, a.2)
    } else {
        (b.0, b.2)
    };
    Ok((x, pole))
}

/// Cost of continuing `branch` with `mode`, whose MAC with the branch's last shape is `mac`.
fn pairing_cost(branch: &Branch, mode: &SystemMode, mac: f64) -> f64 {
    let prev = branch
        .eigenvalues
        .last()
        .copied()
        .unwrap_or(mode.eigenvalue);
    let scale = prev.norm().max(mode.eigenvalue.norm()).max(1.0);
    (1.0 - mac) + 0.05 * ((prev - mode.eigenvalue).norm() / scale).min(1.0)
}

/// Kind of a mode from its standstill shape.
fn classify(model: &SupportedRotor, fidelity: Fidelity, mode: &SystemMode) -> ModeKind {
    if damping_ratio(mode.eigenvalue) > RELAXATION_DAMPING_RATIO {
        return ModeKind::Relaxation;
    }
    let x = model.to_physical(fidelity, &mode.shape);
    let m = &model.full.matrices.mass;
    let total_ke: f64 = (0..x.len())
        .map(|i| {
            (0..x.len())
                .map(|j| (x[i].conj() * x[j] * m[(i, j)]).re)
                .sum::<f64>()
        })
        .sum();
    let bearing_ke: f64 = model
        .supports
        .iter()
        .enumerate()
        .map(|(i, s)| s.bearing_mass_kg * x[model.bearing_dof(i)].norm_sqr())
        .sum();
    if bearing_ke > 0.5 * total_ke {
        return ModeKind::Bearing;
    }
    let (shaft, support) = model.energy_split(&x);
    if shaft > support {
        return ModeKind::Bending(0);
    }
    if model.supports.len() < 2 {
        return ModeKind::Rigid;
    }
    let first = x[2 * model.supports[0].node];
    let last = x[2 * model.supports[model.supports.len() - 1].node];
    if (first * last.conj()).re >= 0.0 {
        ModeKind::Cylindrical
    } else {
        ModeKind::Conical
    }
}

fn number_bending_modes(branches: &mut [Branch]) {
    for whirl in [Whirl::Forward, Whirl::Backward] {
        let mut idx: Vec<usize> = (0..branches.len())
            .filter(|&i| branches[i].whirl == whirl && branches[i].kind.is_flexural())
            .collect();
        idx.sort_by(|&a, &b| {
            branches[a].eigenvalues[0]
                .norm()
                .total_cmp(&branches[b].eigenvalues[0].norm())
        });
        for (n, i) in idx.into_iter().enumerate() {
            branches[i].kind = ModeKind::Bending(n as u32 + 1);
        }
    }
}

/// Minimum-cost perfect assignment of rows to columns of a square matrix (Hungarian method,
/// O(n^3)); `result[row] = column`.
fn min_cost_assignment(cost: &DMatrix<f64>) -> Vec<usize> {
    let n = cost.nrows();
    let (mut u, mut v) = (vec![0.0; n + 1], vec![0.0; n + 1]);
    let (mut p, mut way) = (vec![0usize; n + 1], vec![0usize; n + 1]);
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=n {
                if !used[j] {
                    let cur = cost[(i0 - 1, j - 1)] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![0; n];
    for j in 1..=n {
        if p[j] != 0 {
            out[p[j] - 1] = j - 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assignment_finds_the_optimum() {
        let c = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 3.0, 2.0, 0.0, 5.0, 3.0, 2.0, 2.0]);
        let a = min_cost_assignment(&c);
        let total: f64 = a.iter().enumerate().map(|(i, &j)| c[(i, j)]).sum();
        assert_eq!(total, 5.0); // (0,1) + (1,0) + (2,2)
    }

    #[test]
    fn ordinal_labels() {
        let labels: Vec<String> = [1, 2, 3, 4, 11, 12, 21]
            .iter()
            .map(|&n| ModeKind::Bending(n).to_string())
            .collect();
        assert_eq!(
            labels,
            [
                "1st bending",
                "2nd bending",
                "3rd bending",
                "4th bending",
                "11th bending",
                "12th bending",
                "21st bending"
            ]
        );
    }
}
