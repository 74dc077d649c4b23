//! The lowest eigenpairs of a sparse symmetric pencil `K x = mu M x`: the DOFs ordered for a
//! narrow band (reverse Cuthill-McKee), Sturm-sequence bisection on band `LDL^T` factors of
//! `K - sigma M`, then inverse iteration for the vectors; band solves of `K - sigma M` too.
//!
//! A beam model couples each node only to its neighbours, so its matrices are banded once the
//! DOFs run along the shaft; a bearing mass joined to one node fits into the band next to it.
//! Each factorisation then costs `n b^2` instead of the dense solver's `n^3`, and only the modes
//! asked for are computed. By Sylvester's law of inertia, the number of negative pivots of
//! `K - sigma M = L D L^T` is the number of eigenvalues below `sigma` (M positive definite), so
//! bisection on that count brackets every eigenvalue and misses none. A lone eigenvalue's
//! bracket is narrowed to 5 %, and its iteration's shift then moves to the Rayleigh quotient,
//! which converges in a few sweeps; when a neighbour just outside the bracket draws the
//! iteration away, the bracket is narrowed to 0.1 % and the eigenvalue solved again.
//! Eigenvalues closer than the bisection's resolution (the two rigid-body modes of a free
//! rotor) are solved together by block inverse iteration. Every pair is checked against its
//! residual and its bracket, and the set against M-orthonormality; when a check fails, or the
//! band is too wide to gain anything, the dense solver answers instead.

use super::FemError;
use super::eigen::{SymmetricModes, symmetric_generalized};
use nalgebra::{DMatrix, DVector};

mod spectrum;

/// Relative width to which bisection brackets a lone eigenvalue before inverse iteration
/// (about the shift, the iteration then gains this over the relative gap to the next
/// eigenvalue per sweep, until the shift moves to the Rayleigh quotient).
const SINGLE_REL: f64 = 0.05;
/// The width a lone eigenvalue's bracket is narrowed to when the iteration in the wider one
/// was drawn to a neighbour just outside it.
const SINGLE_REL_FINE: f64 = 1e-3;
/// Relative width below which eigenvalues that bisection has not split are one cluster.
const BRACKET_REL: f64 = 1e-9;
/// Relative residual `|K x - mu M x| / |K x|` at which the iteration stops.
const RESIDUAL_REL: f64 = 1e-11;
/// Largest relative residual of a pair accepted once the iteration stops gaining (rounding
/// sets a floor a little above `RESIDUAL_REL` for some modes).
const RESIDUAL_STALLED_REL: f64 = 1e-8;
/// Sweeps after which the shift of a lone eigenvalue's iteration moves to its Rayleigh
/// quotient (one factorisation each; the iteration then converges in a sweep or two).
const RAYLEIGH_SWEEPS: [usize; 2] = [1, 3];
/// Inverse-iteration sweeps per bracket at most.
const MAX_SWEEPS: usize = 40;
/// The band is used only when it is at most this share of the order.
const MAX_BAND_SHARE: f64 = 0.25;

/// The eigenpairs with `mu <= max_eigenvalue`, ascending and M-orthonormal, and at least
/// `min_count` of them (the lowest) when fewer lie below. `K` symmetric, `M` symmetric
/// positive definite.
pub fn lowest_modes(
    k: &DMatrix<f64>,
    m: &DMatrix<f64>,
    max_eigenvalue: f64,
    min_count: usize,
) -> Result<SymmetricModes, FemError> {
    Pencil::new(k, m)?.lowest_modes(max_eigenvalue, min_count)
}

/// Whether the symmetric matrix `a` is positive definite: every pivot of its band `LDL^T`
/// positive (its dense Cholesky factor's existence when the band is too wide).
pub fn positive_definite(a: &DMatrix<f64>) -> bool {
    Pencil::new(a, a).is_ok_and(|mut p| p.mass_positive_definite())
}

/// Solutions `x` of `(K - sigma M) x = b` for each `b` of `rhs`, from band factors (from a
/// dense LU when the band is too wide or a pivot vanishes).
pub fn shifted_solve(
    k: &DMatrix<f64>,
    m: &DMatrix<f64>,
    sigma: f64,
    rhs: &[DVector<f64>],
) -> Result<Vec<DVector<f64>>, FemError> {
    Pencil::new(k, m)?.shifted_solve(sigma, rhs)
}

/// A symmetric pencil `(K, M)` made ready once for its lowest modes and for solves of
/// `K - sigma M` (a model needs both of the same matrices): its band form when the band is
/// narrow, and the dense matrices for what the band cannot do.
pub struct Pencil<'a> {
    k: &'a DMatrix<f64>,
    m: &'a DMatrix<f64>,
    band: Option<BandPencil>,
}

impl<'a> Pencil<'a> {
    /// `K` and `M` square, of one order.
    pub fn new(k: &'a DMatrix<f64>, m: &'a DMatrix<f64>) -> Result<Self, FemError> {
        let n = m.nrows();
        if k.nrows() != n || k.ncols() != n || m.ncols() != n {
            return Err(FemError::Numerical(format!(
                "pencil of a {}x{} stiffness and a {}x{} mass",
                k.nrows(),
                k.ncols(),
                n,
                m.ncols()
            )));
        }
        Ok(Self {
            k,
            m,
            band: BandPencil::new(k, m),
        })
    }

    /// `K` and `M`.
    pub fn matrices(&self) -> (&'a DMatrix<f64>, &'a DMatrix<f64>) {
        (self.k, self.m)
    }

    /// Whether `M` is positive definite: every pivot of its band `LDL^T` positive (its dense
    /// Cholesky factor's existence when the band is too wide).
    pub fn mass_positive_definite(&mut self) -> bool {
        match &mut self.band {
            Some(p) => {
                p.work.copy_from_slice(&p.m);
                p.eliminate() == Some(0)
            }
            None => self.m.clone().cholesky().is_some(),
        }
    }

    /// As `lowest_modes`.
    pub fn lowest_modes(
        &mut self,
        max_eigenvalue: f64,
        min_count: usize,
    ) -> Result<SymmetricModes, FemError> {
        let (k, m) = (self.k, self.m);
        match &mut self.band {
            Some(p) => match p.lowest(max_eigenvalue, min_count) {
                Some(modes) => Ok(modes),
                None => {
                    tracing::debug!("band eigen-solver failed its checks; dense solver used");
                    dense_lowest(k, m, max_eigenvalue, min_count)
                }
            },
            None => dense_lowest(k, m, max_eigenvalue, min_count),
        }
    }

    /// As `shifted_solve`.
    pub fn shifted_solve(
        &mut self,
        sigma: f64,
        rhs: &[DVector<f64>],
    ) -> Result<Vec<DVector<f64>>, FemError> {
        let (k, m) = (self.k, self.m);
        if let Some(p) = &mut self.band
            && p.factor(sigma).is_some()
        {
            let n = p.n;
            let (mut x, mut kx, mut mx) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            let mut solved = Vec::with_capacity(rhs.len());
            // no pivoting: kept only when every solution satisfies its equations
            let mut accurate = true;
            for b in rhs {
                for (new, &old) in p.order.iter().enumerate() {
                    x[new] = b[old];
                }
                p.solve(&mut x);
                p.mul(&p.k, &x, &mut kx);
                p.mul(&p.m, &x, &mut mx);
                let (mut r2, mut x2, mut b2) = (0.0f64, 0.0f64, 0.0f64);
                for (new, &old) in p.order.iter().enumerate() {
                    r2 += (kx[new] - sigma * mx[new] - b[old]).powi(2);
                    x2 += x[new] * x[new];
                    b2 += b[old] * b[old];
                }
                let scale = b2.sqrt().max(p.k_bound * x2.sqrt());
                accurate &= r2.is_finite() && r2.sqrt() <= RESIDUAL_STALLED_REL * scale;
                let mut out = DVector::zeros(n);
                for (new, &old) in p.order.iter().enumerate() {
                    out[old] = x[new];
                }
                solved.push(out);
            }
            if accurate {
                return Ok(solved);
            }
        }
        let lu = (k - m * sigma).lu();
        rhs.iter()
            .map(|b| {
                lu.solve(b)
                    .ok_or_else(|| FemError::Numerical(format!("K - {sigma:e} M is singular")))
            })
            .collect()
    }
}

fn dense_lowest(
    k: &DMatrix<f64>,
    m: &DMatrix<f64>,
    max_eigenvalue: f64,
    min_count: usize,
) -> Result<SymmetricModes, FemError> {
    let all = symmetric_generalized(k, m)?;
    let count = all
        .eigenvalues
        .iter()
        .take_while(|&&mu| mu <= max_eigenvalue)
        .count()
        .max(min_count)
        .min(all.eigenvalues.len());
    Ok(SymmetricModes {
        eigenvalues: all.eigenvalues[..count].to_vec(),
        vectors: all.vectors.columns(0, count).into_owned(),
    })
}

/// The pencil in lower band storage, its DOFs permuted for a narrow band.
struct BandPencil {
    n: usize,
    /// Half bandwidth.
    b: usize,
    /// `order[new] = old` DOF.
    order: Vec<usize>,
    /// Lower band, column `j` at `j * (b + 1)`, entry `(i, j)` (`i >= j`) at offset `i - j`.
    k: Vec<f64>,
    m: Vec<f64>,
    /// Scratch: the factor of the last `K - sigma M`, same layout (`D` on the diagonal).
    work: Vec<f64>,
    /// Largest absolute row sum of `K` (a bound on its norm).
    k_bound: f64,
}

impl BandPencil {
    fn new(k: &DMatrix<f64>, m: &DMatrix<f64>) -> Option<Self> {
        let n = m.nrows();
        if n < 8 || m.ncols() != n || k.shape() != (n, n) {
            return None;
        }
        let adjacency = pattern(k, m);
        let order = reverse_cuthill_mckee(&adjacency);
        let mut position = vec![0; n];
        for (new, &old) in order.iter().enumerate() {
            position[old] = new;
        }
        let mut b = 0;
        for (i, neighbours) in adjacency.iter().enumerate() {
            for &j in neighbours {
                b = b.max(position[i].abs_diff(position[j]));
            }
        }
        if b as f64 > MAX_BAND_SHARE * n as f64 {
            return None;
        }
        let w = b + 1;
        let mut kb = vec![0.0; n * w];
        let mut mb = vec![0.0; n * w];
        for j in 0..n {
            for d in 0..w.min(n - j) {
                let (oi, oj) = (order[j + d], order[j]);
                // symmetric parts: tiny asymmetries of assembly averaged out
                kb[j * w + d] = 0.5 * (k[(oi, oj)] + k[(oj, oi)]);
                mb[j * w + d] = 0.5 * (m[(oi, oj)] + m[(oj, oi)]);
            }
        }
        let mut p = Self {
            n,
            b,
            order,
            k: kb,
            m: mb,
            work: vec![0.0; n * w],
            k_bound: 0.0,
        };
        p.k_bound = p.row_sum_bound(&p.k);
        Some(p)
    }

    /// Factors `K - sigma M = L D L^T` (no pivoting) into `work`; the number of negative
    /// pivots, or `None` when a pivot vanishes.
    fn factor(&mut self, sigma: f64) -> Option<usize> {
        for (a, (k, m)) in self.work.iter_mut().zip(self.k.iter().zip(&self.m)) {
            *a = k - sigma * m;
        }
        self.eliminate()
    }

    /// Factors the band matrix in `work` in place, `L D L^T` (no pivoting); the number of
    /// negative pivots, or `None` when a pivot vanishes.
    fn eliminate(&mut self) -> Option<usize> {
        let (n, w) = (self.n, self.b + 1);
        let a = &mut self.work;
        let mut negative = 0;
        // right-looking: each column, once final, updates the columns after it in the band, so
        // that the next pivot waits for one update only (the elimination is a chain of pivots;
        // the order of every entry's updates is the left-looking one's, and so is the result)
        for j in 0..n {
            let (head, tail) = a.split_at_mut((j + 1) * w);
            let col = &mut head[j * w..];
            let d = col[0];
            if d == 0.0 || !d.is_finite() {
                return None;
            }
            if d < 0.0 {
                negative += 1;
            }
            let below = (n - j).min(w);
            let inv = 1.0 / d;
            col[1..below].iter_mut().for_each(|x| *x *= inv);
            for t in 1..below {
                let dl = col[t] * d;
                if dl == 0.0 {
                    continue;
                }
                // rows j+t.. of column j update column j+t
                let target = &mut tail[(t - 1) * w..(t - 1) * w + (below - t)];
                for (x, l) in target.iter_mut().zip(&col[t..below]) {
                    *x -= l * dl;
                }
            }
        }
        Some(negative)
    }

    /// Number of eigenvalues below `sigma`, nudging `sigma` off a vanishing pivot.
    fn count_below(&mut self, sigma: f64) -> Option<usize> {
        let mut s = sigma;
        for _ in 0..4 {
            if let Some(c) = self.factor(s) {
                return Some(c);
            }
            s += (s.abs() * 1e-12).max(f64::MIN_POSITIVE);
        }
        None
    }

    /// Solves `L D L^T y = x` in place with the factor in `work`.
    fn solve(&self, x: &mut [f64]) {
        let (n, w) = (self.n, self.b + 1);
        let a = &self.work;
        // (slices, so that the loops hold no index checks; the order of the operations on
        // every entry is the plain loops')
        for j in 0..n {
            let len = w.min(n - j);
            let (head, tail) = x.split_at_mut(j + 1);
            let xj = head[j];
            for (xi, l) in tail[..len - 1].iter_mut().zip(&a[j * w + 1..j * w + len]) {
                *xi -= l * xj;
            }
        }
        for (xj, d) in x.iter_mut().zip(a.chunks_exact(w)) {
            *xj /= d[0];
        }
        for j in (0..n).rev() {
            let len = w.min(n - j);
            let (head, tail) = x.split_at_mut(j + 1);
            let mut s = head[j];
            for (xi, l) in tail[..len - 1].iter().zip(&a[j * w + 1..j * w + len]) {
                s -= l * xi;
            }
            head[j] = s;
        }
    }

    /// `y = A x` for a band matrix `A` (`self.k` or `self.m`).
    fn mul(&self, band: &[f64], x: &[f64], y: &mut [f64]) {
        let (n, w) = (self.n, self.b + 1);
        y.iter_mut().for_each(|v| *v = 0.0);
        // (as in `solve`: slices, and every entry's sum in the plain loop's order)
        for j in 0..n {
            let len = w.min(n - j);
            let col = &band[j * w..j * w + len];
            let (xs, ys) = (&x[j..j + len], &mut y[j..j + len]);
            let xj = xs[0];
            let mut yj = ys[0] + col[0] * xj;
            for ((yi, &xi), &a) in ys[1..].iter_mut().zip(&xs[1..]).zip(&col[1..]) {
                *yi += a * xj;
                yj += a * xi;
            }
            ys[0] = yj;
        }
    }
}

/// Calls `f(i, j)` for every entry `(i, j)` nonzero in `K` or in `M` (both `n x n`), column
/// by column (the storage's order).
fn for_each_nonzero(k: &DMatrix<f64>, m: &DMatrix<f64>, mut f: impl FnMut(usize, usize)) {
    let n = m.nrows();
    let columns = k
        .as_slice()
        .chunks_exact(n)
        .zip(m.as_slice().chunks_exact(n));
    // FE matrices are mostly zeros: runs of them are passed over a chunk at a time
    const LANES: usize = 8;
    for (j, (kc, mc)) in columns.enumerate() {
        for (start, (kk, mm)) in kc
            .chunks(LANES)
            .zip(mc.chunks(LANES))
            .enumerate()
            .map(|(c, pair)| (c * LANES, pair))
        {
            let any = kk
                .iter()
                .zip(mm)
                .fold(false, |any, (&kij, &mij)| any | (kij != 0.0) | (mij != 0.0));
            if !any {
                continue;
            }
            for (i, (&kij, &mij)) in kk.iter().zip(mm).enumerate() {
                if kij != 0.0 || mij != 0.0 {
                    f(start + i, j);
                }
            }
        }
    }
}

/// The symmetric pattern of `K + M` off the diagonal: each DOF's neighbours, ascending.
fn pattern(k: &DMatrix<f64>, m: &DMatrix<f64>) -> Vec<Vec<usize>> {
    let mut adjacency: Vec<Vec<usize>> = vec![Vec::new(); m.nrows()];
    for_each_nonzero(k, m, |i, j| {
        if i != j {
            adjacency[i].push(j);
            adjacency[j].push(i);
        }
    });
    for a in &mut adjacency {
        a.sort_unstable();
        a.dedup();
    }
    adjacency
}

/// A DOF order with a narrow band: reverse Cuthill-McKee on the pattern (`pattern`), each
/// connected part started from a node of least degree.
fn reverse_cuthill_mckee(adjacency: &[Vec<usize>]) -> Vec<usize> {
    let n = adjacency.len();
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    while order.len() < n {
        let Some(lowest) = (0..n)
            .filter(|&i| !seen[i])
            .min_by_key(|&i| (adjacency[i].len(), i))
        else {
            break;
        };
        let start = pseudo_peripheral(lowest, adjacency, &seen);
        seen[start] = true;
        let mut head = order.len();
        order.push(start);
        while head < order.len() {
            let v = order[head];
            head += 1;
            let mut next: Vec<usize> = adjacency[v].iter().copied().filter(|&u| !seen[u]).collect();
            next.sort_by_key(|&u| (adjacency[u].len(), u));
            for u in next {
                seen[u] = true;
                order.push(u);
            }
        }
    }
    order.reverse();
    order
}

/// A node of `from`'s component (among the unseen) at nearly the largest distance from the
/// others (George and Liu): from `from`, the lowest-degree node of the last breadth-first
/// level, again while that level moves farther. Started there, the ordering runs along a
/// shaft from one end; started at the lowest-degree node, a bearing mass's DOF (one
/// neighbour) half way along, it runs both ways at once and doubles the band.
fn pseudo_peripheral(from: usize, adjacency: &[Vec<usize>], seen: &[bool]) -> usize {
    let n = adjacency.len();
    let mut depth = vec![usize::MAX; n];
    // (eccentricity, lowest-degree node of the last level)
    let mut levels = |root: usize| -> (usize, usize) {
        depth.iter_mut().for_each(|d| *d = usize::MAX);
        depth[root] = 0;
        let mut queue = std::collections::VecDeque::from([root]);
        let (mut ecc, mut far) = (0, root);
        while let Some(v) = queue.pop_front() {
            let d = depth[v];
            if d > ecc || (d == ecc && adjacency[v].len() < adjacency[far].len()) {
                (ecc, far) = (d, v);
            }
            for &u in &adjacency[v] {
                if !seen[u] && depth[u] == usize::MAX {
                    depth[u] = d + 1;
                    queue.push_back(u);
                }
            }
        }
        (ecc, far)
    };
    let (mut node, (mut ecc, mut far)) = (from, levels(from));
    for _ in 0..n {
        let (e, f) = levels(far);
        if e <= ecc {
            break;
        }
        (node, ecc, far) = (far, e, f);
    }
    node
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` equal masses on equal springs between two walls, DOFs shuffled: eigenvalues
    /// `(4 k / m) sin^2(j pi / (2 (n + 1)))`.
    fn chain(n: usize, shuffle: bool) -> (DMatrix<f64>, DMatrix<f64>) {
        let order: Vec<usize> = if shuffle {
            (0..n).map(|i| (i * 37 + 11) % n).collect()
        } else {
            (0..n).collect()
        };
        let mut k = DMatrix::zeros(n, n);
        let m = DMatrix::identity(n, n) * 2.0;
        for i in 0..n {
            k[(order[i], order[i])] = 2.0 * 5.0;
            if i + 1 < n {
                k[(order[i], order[i + 1])] = -5.0;
                k[(order[i + 1], order[i])] = -5.0;
            }
        }
        (k, m)
    }

    #[test]
    fn a_shifted_solve_satisfies_its_equations() {
        let (k, m) = chain(40, true);
        let rhs: Vec<DVector<f64>> = (0..3)
            .map(|c| DVector::from_fn(40, |i, _| ((i * 5 + c * 11) % 7) as f64 - 3.0))
            .collect();
        // below the spectrum and inside it (negative pivots)
        for sigma in [0.0, 0.37] {
            let x = shifted_solve(&k, &m, sigma, &rhs).unwrap();
            for (x, b) in x.iter().zip(&rhs) {
                let r = (&k * x - &m * x * sigma - b).norm() / b.norm();
                assert!(r < 1e-10, "sigma {sigma}: residual {r:.1e}");
            }
        }
    }

    #[test]
    fn a_mass_hung_half_way_along_a_beam_keeps_the_band_narrow() {
        // a beam of 40 nodes (two DOFs each, every DOF of a node coupled to its neighbours'),
        // and one DOF on a spring to the translation of node 20 (a bearing mass), last in the
        // numbering; the bandwidth a beam's numbering gives is 3, with that DOF put beside
        // its node 4, and an ordering started at it (fewest neighbours) runs both ways and
        // gives 6
        let nodes = 40;
        let n = 2 * nodes + 1;
        let mut k = DMatrix::zeros(n, n);
        for e in 0..nodes - 1 {
            for i in 2 * e..2 * e + 4 {
                for j in 2 * e..2 * e + 4 {
                    k[(i, j)] += if i == j { 4.0 } else { -1.0 };
                }
            }
        }
        let (u, b) = (2 * 20, n - 1);
        k[(u, u)] += 2.0;
        k[(b, b)] += 3.0;
        k[(u, b)] -= 2.0;
        k[(b, u)] -= 2.0;
        let m = DMatrix::identity(n, n);
        let p = BandPencil::new(&k, &m).unwrap();
        assert!(p.b <= 4, "bandwidth {}", p.b);
    }

    #[test]
    fn chain_eigenvalues_match_the_closed_form() {
        let n = 61; // prime, so the stride 37 shuffles every DOF
        let (k, m) = chain(n, true);
        let modes = lowest_modes(&k, &m, 1.0, 0).unwrap();
        let exact: Vec<f64> = (1..=61)
            .map(|j| 4.0 * 5.0 / 2.0 * (j as f64 * std::f64::consts::PI / 124.0).sin().powi(2))
            .filter(|&mu| mu <= 1.0)
            .collect();
        assert_eq!(modes.eigenvalues.len(), exact.len());
        assert!(exact.len() > 3 && exact.len() < n);
        for (a, b) in modes.eigenvalues.iter().zip(&exact) {
            assert!((a - b).abs() < 1e-12 * b.max(1e-3), "{a} vs {b}");
        }
        let mm = modes.vectors.transpose() * &m * &modes.vectors;
        assert!((mm - DMatrix::identity(exact.len(), exact.len())).norm() < 1e-10);
    }

    #[test]
    fn a_free_chain_keeps_both_modes_of_its_double_zero() {
        // two separate free chains: the rigid mode at 0 is double, then equal pairs
        let n = 20;
        let mut k = DMatrix::zeros(2 * n, 2 * n);
        for part in 0..2 {
            for i in 0..(n - 1) {
                let (a, b) = (part * n + i, part * n + i + 1);
                k[(a, a)] += 3.0;
                k[(b, b)] += 3.0;
                k[(a, b)] -= 3.0;
                k[(b, a)] -= 3.0;
            }
        }
        let m = DMatrix::identity(2 * n, 2 * n);
        let modes = lowest_modes(&k, &m, 0.5, 0).unwrap();
        // free chain of n: 2 k (1 - cos(j pi / n)), j = 0..n-1, each twice
        let exact: Vec<f64> = (0..n)
            .map(|j| 6.0 * (1.0 - (j as f64 * std::f64::consts::PI / n as f64).cos()))
            .filter(|&mu| mu <= 0.5)
            .flat_map(|mu| [mu, mu])
            .collect();
        assert_eq!(modes.eigenvalues.len(), exact.len());
        for (a, b) in modes.eigenvalues.iter().zip(&exact) {
            assert!((a - b).abs() < 1e-10, "{a} vs {b}");
        }
        let c = exact.len();
        let mm = modes.vectors.transpose() * &m * &modes.vectors;
        let dev = (mm - DMatrix::identity(c, c)).norm();
        assert!(dev < 1e-9, "{dev:e}");
        let r = &k * &modes.vectors
            - &m * &modes.vectors
                * DMatrix::from_diagonal(&DVector::from_vec(modes.eigenvalues.clone()));
        assert!(r.norm() < 1e-9);
    }

    /// The prototype's two pencils (the supported system of the reduction, the free rotor of
    /// the hammer test) and their cut-offs.
    fn prototype_pencils() -> Vec<(&'static str, DMatrix<f64>, DMatrix<f64>, f64)> {
        let cfg = crate::config::RigConfig::parse(
            crate::config::DEFAULT_CONFIG,
            std::path::Path::new("prototype.toml"),
        )
        .unwrap();
        let rig = crate::rig::RigModel::build(&cfg).unwrap();
        let supported = rig.supported.as_ref().unwrap();
        let full = &supported.full.matrices;
        let free = rig.free_rotor().matrices();
        let w2 = |f_hz: f64| (2.0 * std::f64::consts::PI * f_hz).powi(2);
        vec![
            (
                "supported",
                full.stiffness.clone(),
                full.mass.clone(),
                w2(cfg.analysis.reduction_max_mode_freq_hz),
            ),
            ("free", free.stiffness, free.mass, w2(40e3)),
        ]
    }

    /// The band `LDL^T` the textbook's way: each column from the columns before it
    /// (left-looking), the elimination `eliminate` replaced.
    fn left_looking(p: &BandPencil, sigma: f64) -> (Option<usize>, Vec<f64>) {
        let (n, b, w) = (p.n, p.b, p.b + 1);
        let mut a: Vec<f64> = p.k.iter().zip(&p.m).map(|(k, m)| k - sigma * m).collect();
        let mut negative = 0;
        for j in 0..n {
            let (done, rest) = a.split_at_mut(j * w);
            let col = &mut rest[..w];
            for c in j.saturating_sub(b)..j {
                let prior = &done[c * w..(c + 1) * w];
                let dl = prior[j - c] * prior[0];
                if dl == 0.0 {
                    continue;
                }
                let len = (c + w).min(n) - j;
                for (x, l) in col[..len].iter_mut().zip(&prior[j - c..j - c + len]) {
                    *x -= l * dl;
                }
            }
            let d = col[0];
            if d == 0.0 || !d.is_finite() {
                return (None, a);
            }
            if d < 0.0 {
                negative += 1;
            }
            let below = (n - j).min(w);
            let inv = 1.0 / d;
            col[1..below].iter_mut().for_each(|x| *x *= inv);
        }
        (Some(negative), a)
    }

    #[test]
    fn the_right_looking_elimination_gives_the_left_looking_factors_to_the_bit() {
        for (name, k, m, cut) in prototype_pencils() {
            let mut p = BandPencil::new(&k, &m).unwrap();
            // below the spectrum, among the modes (negative pivots), past the cut-off
            for share in [-1e-3, 1e-4, 0.02, 0.3, 0.97, 2.5] {
                let sigma = share * cut;
                let (count, factors) = left_looking(&p, sigma);
                assert_eq!(p.factor(sigma), count, "{name} at {share} of the cut-off");
                let same = p
                    .work
                    .iter()
                    .zip(&factors)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "{name} at {share} of the cut-off: factors differ");
                if share >= 0.02 {
                    assert!(count.is_some_and(|c| c > 0), "{name} at {share}: {count:?}");
                }
            }
        }
    }

    #[test]
    fn a_pencil_checks_its_mass_as_a_lone_matrix_is_checked() {
        // the mass checked in the order the stiffness' pattern gives, and alone
        let (k, m) = chain(30, true);
        let mut indefinite = m.clone();
        indefinite[(7, 7)] = -0.5;
        for (mass, expected) in [(m, true), (indefinite, false)] {
            assert_eq!(
                Pencil::new(&k, &mass).unwrap().mass_positive_definite(),
                expected
            );
            assert_eq!(positive_definite(&mass), expected);
        }
        // too small for a band: the dense Cholesky factor
        assert!(positive_definite(&DMatrix::identity(4, 4)));
        assert!(!positive_definite(&DMatrix::from_diagonal_element(
            4, 4, -1.0
        )));
    }

    /// The band solve and product as plain indexed loops, which `solve` and `mul` replaced.
    fn plain_solve(p: &BandPencil, x: &mut [f64]) {
        let (n, w) = (p.n, p.b + 1);
        let a = &p.work;
        for j in 0..n {
            let xj = x[j];
            for i in (j + 1)..(j + w).min(n) {
                x[i] -= a[j * w + (i - j)] * xj;
            }
        }
        for j in 0..n {
            x[j] /= a[j * w];
        }
        for j in (0..n).rev() {
            let mut s = x[j];
            for i in (j + 1)..(j + w).min(n) {
                s -= a[j * w + (i - j)] * x[i];
            }
            x[j] = s;
        }
    }

    fn plain_mul(p: &BandPencil, band: &[f64], x: &[f64], y: &mut [f64]) {
        let (n, w) = (p.n, p.b + 1);
        y.iter_mut().for_each(|v| *v = 0.0);
        for j in 0..n {
            y[j] += band[j * w] * x[j];
            for i in (j + 1)..(j + w).min(n) {
                let a = band[j * w + (i - j)];
                y[i] += a * x[j];
                y[j] += a * x[i];
            }
        }
    }

    #[test]
    fn band_solves_and_products_keep_the_plain_loops_bits() {
        for (name, k, m, cut) in prototype_pencils() {
            let mut p = BandPencil::new(&k, &m).unwrap();
            let x: Vec<f64> = (0..p.n).map(|i| ((i * 7919) % 113) as f64 - 50.0).collect();
            let same =
                |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(u, v)| u.to_bits() == v.to_bits());
            for band in [&p.k, &p.m] {
                let (mut a, mut b) = (vec![0.0; p.n], vec![0.0; p.n]);
                p.mul(band, &x, &mut a);
                plain_mul(&p, band, &x, &mut b);
                assert!(same(&a, &b), "{name}: products differ");
            }
            p.factor(0.3 * cut).unwrap();
            let (mut a, mut b) = (x.clone(), x.clone());
            p.solve(&mut a);
            plain_solve(&p, &mut b);
            assert!(same(&a, &b), "{name}: solutions differ");
        }
    }
}
