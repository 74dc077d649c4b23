//! Dense eigen-solvers: the real symmetric generalized problem `K x = w^2 M x`, and the complex
//! non-Hermitian problem `A x = lambda x` with right and left eigenvectors.
//!
//! The complex solver takes nalgebra's Schur form `A = Q T Q^H` (T upper triangular) and solves
//! the triangular systems for the eigenvectors, which nalgebra does not provide.

use super::FemError;
use nalgebra::{Complex, DMatrix, DVector};

pub type C64 = Complex<f64>;

/// Eigenvalues ascending, with M-orthonormal eigenvectors as columns.
#[derive(Clone, Debug)]
pub struct SymmetricModes {
    pub eigenvalues: Vec<f64>,
    pub vectors: DMatrix<f64>,
}

/// Solves `K x = mu M x` for symmetric `K` and symmetric positive definite `M`.
pub fn symmetric_generalized(
    k: &DMatrix<f64>,
    m: &DMatrix<f64>,
) -> Result<SymmetricModes, FemError> {
    let n = m.nrows();
    let chol = m
        .clone()
        .cholesky()
        .ok_or_else(|| FemError::Numerical("mass matrix is not positive definite".into()))?;
    let l = chol.l();
    // C = L^-1 K L^-T
    let linv_k = l
        .solve_lower_triangular(k)
        .ok_or_else(|| FemError::Numerical("singular Cholesky factor".into()))?;
    let c = l
        .solve_lower_triangular(&linv_k.transpose())
        .ok_or_else(|| FemError::Numerical("singular Cholesky factor".into()))?;
    let c = (&c + c.transpose()) * 0.5;
    let eig = c.symmetric_eigen();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let y = DMatrix::from_fn(n, n, |i, j| eig.eigenvectors[(i, order[j])]);
    // x = L^-T y
    let vectors = l
        .transpose()
        .solve_upper_triangular(&y)
        .ok_or_else(|| FemError::Numerical("singular Cholesky factor".into()))?;
    Ok(SymmetricModes {
        eigenvalues: order.iter().map(|&i| eig.eigenvalues[i]).collect(),
        vectors,
    })
}

/// Eigenvalues of a complex matrix with right eigenvectors `A x = lambda x` and left
/// eigenvectors `y^H A = lambda y^H`, both as columns in the order of `values`.
#[derive(Clone, Debug)]
pub struct ComplexEigen {
    pub values: Vec<C64>,
    pub right: DMatrix<C64>,
    pub left: DMatrix<C64>,
}

/// Eigen-decomposition of a general complex matrix.
pub fn complex_eigen(a: DMatrix<C64>) -> Result<ComplexEigen, FemError> {
    let n = a.nrows();
    let scale = a
        .iter()
        .map(|x| x.norm())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let schur = a.try_schur(1e-14, 200 * n.max(10)).ok_or_else(|| {
        FemError::Numerical(format!(
            "complex Schur decomposition of a {n}x{n} matrix did not converge"
        ))
    })?;
    let (q, t) = schur.unpack();
    let values: Vec<C64> = (0..n).map(|k| t[(k, k)]).collect();
    // Smallest pivot allowed when two eigenvalues coincide (LAPACK's trevc does the same).
    let tiny = scale * f64::EPSILON * n as f64;
    let guard = |d: C64| {
        if d.norm() < tiny {
            C64::new(tiny, 0.0)
        } else {
            d
        }
    };

    let mut v = DMatrix::<C64>::zeros(n, n);
    let mut w = DMatrix::<C64>::zeros(n, n);
    for k in 0..n {
        let lambda = values[k];
        // right: (T - lambda I) v = 0, v_k = 1, v_j = 0 for j > k
        v[(k, k)] = C64::new(1.0, 0.0);
        for i in (0..k).rev() {
            let mut s = C64::new(0.0, 0.0);
            for j in (i + 1)..=k {
                s += t[(i, j)] * v[(j, k)];
            }
            v[(i, k)] = -s / guard(t[(i, i)] - lambda);
        }
        // left: T^H w = conj(lambda) w, w_k = 1, w_j = 0 for j < k
        w[(k, k)] = C64::new(1.0, 0.0);
        for i in (k + 1)..n {
            let mut s = C64::new(0.0, 0.0);
            for j in k..i {
                s += t[(j, i)].conj() * w[(j, k)];
            }
            w[(i, k)] = -s / guard(t[(i, i)].conj() - lambda.conj());
        }
    }
    let mut right = &q * v;
    let mut left = &q * w;
    for mut col in right.column_iter_mut().chain(left.column_iter_mut()) {
        let norm = col.norm();
        if norm > 0.0 {
            col /= C64::new(norm, 0.0);
        }
    }
    Ok(ComplexEigen {
        values,
        right,
        left,
    })
}

/// `A x` for a real matrix and a complex vector.
pub fn real_mul(a: &DMatrix<f64>, x: &DVector<C64>) -> DVector<C64> {
    let re = a * x.map(|c| c.re);
    let im = a * x.map(|c| c.im);
    re.zip_map(&im, C64::new)
}

/// `A^T x` for a real matrix and a complex vector.
pub fn real_tr_mul(a: &DMatrix<f64>, x: &DVector<C64>) -> DVector<C64> {
    let re = a.tr_mul(&x.map(|c| c.re));
    let im = a.tr_mul(&x.map(|c| c.im));
    re.zip_map(&im, C64::new)
}

/// `x^H y` of two complex vectors (nalgebra vectors or slices).
pub fn dot_h<'a>(
    x: impl IntoIterator<Item = &'a C64>,
    y: impl IntoIterator<Item = &'a C64>,
) -> C64 {
    x.into_iter().zip(y).map(|(a, b)| a.conj() * b).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }

    #[test]
    fn complex_eigenpairs_satisfy_their_equations() {
        let mut s = 7;
        let n = 30;
        let a = DMatrix::from_fn(n, n, |_, _| C64::new(lcg(&mut s), lcg(&mut s)));
        let e = complex_eigen(a.clone()).unwrap();
        for k in 0..n {
            let x = e.right.column(k).into_owned();
            let y = e.left.column(k).into_owned();
            let l = e.values[k];
            let r = &a * &x - &x * l;
            assert!(r.norm() < 1e-10, "right residual {}", r.norm());
            let rl = a.adjoint() * &y - &y * l.conj();
            assert!(rl.norm() < 1e-10, "left residual {}", rl.norm());
        }
    }

    #[test]
    fn generalized_symmetric_two_masses() {
        // two masses 1 and 2 kg on springs: ground - k - m1 - k - m2
        let k = DMatrix::from_row_slice(2, 2, &[2.0, -1.0, -1.0, 1.0]);
        let m = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 2.0]);
        let e = symmetric_generalized(&k, &m).unwrap();
        // det(K - mu M) = 2 mu^2 - 5 mu + 1 = 0
        let disc = (25.0f64 - 8.0).sqrt();
        let exact = [(5.0 - disc) / 4.0, (5.0 + disc) / 4.0];
        for (a, b) in e.eigenvalues.iter().zip(exact) {
            assert!((a - b).abs() < 1e-14);
        }
        let mm = e.vectors.transpose() * &m * &e.vectors;
        assert!((mm - DMatrix::identity(2, 2)).norm() < 1e-13);
    }
}
