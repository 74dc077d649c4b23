//! Products with the model's matrices that are held dense but are mostly zero (a beam couples
//! each node to its neighbours only): the congruence `V^T A V` and `A x`, skipping the zeros.

use nalgebra::{DMatrix, DVector};

/// `V^T A V`, symmetrised (the projections of symmetric matrices; assembly leaves asymmetries
/// of rounding only). `A` is `n x n`, `V` is `n x r`.
pub fn congruence(a: &DMatrix<f64>, v: &DMatrix<f64>) -> DMatrix<f64> {
    let (n, r) = v.shape();
    // rows of V as contiguous slices: vt is r x n, column j = row j of V
    let vt = v.transpose();
    // (V^T A)^T columns: for each column i of A, sum over its nonzeros a_ji of v_j
    let mut va = DMatrix::<f64>::zeros(r, n);
    for (i, col) in a.as_slice().chunks_exact(n).enumerate() {
        let out = &mut va.as_mut_slice()[i * r..(i + 1) * r];
        for_each_nonzero(col, |j, aji| {
            let row = &vt.as_slice()[j * r..(j + 1) * r];
            for (o, &x) in out.iter_mut().zip(row) {
                *o += aji * x;
            }
        });
    }
    // va = V^T A (r x n); V^T A V = va V
    let p = va * v;
    (&p + p.transpose()) * 0.5
}

/// A matrix with the rows from the first to the last nonzero of each column: products that
/// use it many times pass over the zeros outside once.
pub struct ColumnSpans<'a> {
    a: &'a DMatrix<f64>,
    /// `[start, end)` of each column.
    spans: Vec<(usize, usize)>,
}

impl<'a> ColumnSpans<'a> {
    pub fn of(a: &'a DMatrix<f64>) -> Self {
        let n = a.nrows();
        let spans = a
            .as_slice()
            .chunks_exact(n.max(1))
            .map(|col| match col.iter().position(|&v| v != 0.0) {
                Some(start) => (
                    start,
                    col.iter().rposition(|&v| v != 0.0).unwrap_or(start) + 1,
                ),
                None => (0, 0),
            })
            .collect();
        Self { a, spans }
    }

    /// `A x`, each entry summed in column order, the zeros outside the spans left out.
    pub fn mul_vec(&self, x: &DVector<f64>) -> DVector<f64> {
        let n = self.a.nrows();
        let mut y = DVector::zeros(n);
        let out = y.as_mut_slice();
        for ((col, &(start, end)), &xj) in self
            .a
            .as_slice()
            .chunks_exact(n.max(1))
            .zip(&self.spans)
            .zip(x.iter())
        {
            if xj == 0.0 {
                continue;
            }
            for (yi, &aij) in out[start..end].iter_mut().zip(&col[start..end]) {
                *yi += aij * xj;
            }
        }
        y
    }
}

/// Calls `f(i, x[i])` for each nonzero `x[i]`, in order; runs of zeros passed over a chunk
/// at a time (a column of a beam's matrix is zero but for a few entries).
fn for_each_nonzero(x: &[f64], mut f: impl FnMut(usize, f64)) {
    const LANES: usize = 8;
    for (c, chunk) in x.chunks(LANES).enumerate() {
        // branch-free over the chunk, so that it vectorises
        if !chunk.iter().fold(false, |any, &v| any | (v != 0.0)) {
            continue;
        }
        for (i, &v) in chunk.iter().enumerate() {
            if v != 0.0 {
                f(c * LANES + i, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `A x` over every entry of each column, the order `ColumnSpans::mul_vec` keeps.
    fn mul_vec(a: &DMatrix<f64>, x: &DVector<f64>) -> DVector<f64> {
        let n = a.nrows();
        let mut y = DVector::zeros(n);
        let out = y.as_mut_slice();
        for (col, &xj) in a.as_slice().chunks_exact(n).zip(x.iter()) {
            if xj == 0.0 {
                continue;
            }
            for (yi, &aij) in out.iter_mut().zip(col) {
                *yi += aij * xj;
            }
        }
        y
    }

    #[test]
    fn sparse_products_equal_the_dense_ones() {
        // a tridiagonal symmetric matrix with a far coupling, and a full basis
        let n = 9;
        let mut a = DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            a[(i, i)] = 2.0 + i as f64;
            if i + 1 < n {
                a[(i, i + 1)] = -1.0 - 0.1 * i as f64;
                a[(i + 1, i)] = a[(i, i + 1)];
            }
        }
        a[(0, 8)] = 0.5;
        a[(8, 0)] = 0.5;
        let v = DMatrix::from_fn(n, 3, |i, j| {
            ((i * 7 + j * 3) % 5) as f64 - 1.5 + 0.1 * j as f64
        });
        let dense = v.transpose() * &a * &v;
        let sparse = congruence(&a, &v);
        assert!((dense - sparse).norm() < 1e-12);
        let x = DVector::from_fn(n, |i, _| (i as f64 - 4.0) * 0.3);
        assert!((&a * &x - mul_vec(&a, &x)).norm() < 1e-12);
        assert_eq!(ColumnSpans::of(&a).mul_vec(&x), mul_vec(&a, &x));
        // a zero column, and a column with a zero inside its span
        a.column_mut(4).fill(0.0);
        a[(3, 4)] = 1.5;
        a[(6, 4)] = -2.0;
        assert_eq!(ColumnSpans::of(&a).mul_vec(&x), mul_vec(&a, &x));
        a.column_mut(4).fill(0.0);
        assert_eq!(ColumnSpans::of(&a).mul_vec(&x), mul_vec(&a, &x));
    }
}
