//! The eigenpairs of a band pencil: bounds of its spectrum, Sturm-sequence bisection on the
//! inertia count of its factors, and inverse iteration (block inverse iteration for clusters)
//! for the vectors, each pair checked.

use super::*;

impl BandPencil {
    pub(super) fn lowest(
        &mut self,
        max_eigenvalue: f64,
        min_count: usize,
    ) -> Option<SymmetricModes> {
        let n = self.n;
        let min_count = min_count.min(n);
        // an upper bound holding at least min_count eigenvalues
        let mut hi = max_eigenvalue;
        let mut count_hi = self.count_below(hi)?;
        let span = self.spectral_bound();
        while count_hi < min_count {
            hi = if hi > 0.0 { 2.0 * hi } else { span };
            count_hi = self.count_below(hi)?;
            if hi > 4.0 * span {
                return None;
            }
        }
        let resolution = BRACKET_REL * hi.abs().max(f64::MIN_POSITIVE);
        // a lower bound below every eigenvalue (rigid-body modes sit at about 0)
        let mut lo = -resolution;
        while self.count_below(lo)? > 0 {
            lo *= 16.0;
            if lo < -4.0 * span {
                return None;
            }
        }
        if count_hi == 0 {
            return Some(SymmetricModes {
                eigenvalues: Vec::new(),
                vectors: DMatrix::zeros(n, 0),
            });
        }
        let mut brackets = Vec::new();
        self.bisect(
            (lo, 0),
            (hi, count_hi),
            resolution,
            SINGLE_REL,
            &mut brackets,
        )?;
        let mut values = Vec::with_capacity(count_hi);
        let mut vectors: Vec<DVector<f64>> = Vec::with_capacity(count_hi);
        for (a, c, bnd) in brackets {
            if self
                .vectors_in(a, bnd, c, &mut values, &mut vectors)
                .is_some()
            {
                continue;
            }
            // a neighbour close outside drew the iteration away: narrower brackets
            if c > 1 || bnd - a <= SINGLE_REL_FINE * a.abs().max(bnd.abs()) {
                return None;
            }
            let below = self.count_below(a)?;
            let mut fine = Vec::new();
            self.bisect(
                (a, below),
                (bnd, below + c),
                resolution,
                SINGLE_REL_FINE,
                &mut fine,
            )?;
            for (fa, fc, fb) in fine {
                self.vectors_in(fa, fb, fc, &mut values, &mut vectors)?;
            }
        }
        // M-orthonormality of the whole set (close pairs from separate brackets included)
        let mut mx = vec![0.0; n];
        let mut flat: Vec<Vec<f64>> = vectors.iter().map(|v| v.as_slice().to_vec()).collect();
        for i in 0..flat.len() {
            self.mul(&self.m, &flat[i], &mut mx);
            for fj in flat.iter().take(i) {
                let d: f64 = fj.iter().zip(&mx).map(|(a, b)| a * b).sum();
                if d.abs() > 1e-6 {
                    return None;
                }
            }
            let nn: f64 = flat[i].iter().zip(&mx).map(|(a, b)| a * b).sum();
            if (nn - 1.0).abs() > 1e-8 {
                return None;
            }
        }
        // back to the caller's DOF order
        let mut out = DMatrix::zeros(n, flat.len());
        for (c, v) in flat.iter_mut().enumerate() {
            for (new, &old) in self.order.iter().enumerate() {
                out[(old, c)] = v[new];
            }
        }
        Some(SymmetricModes {
            eigenvalues: values,
            vectors: out,
        })
    }

    /// Largest absolute row sum of a band matrix.
    pub(super) fn row_sum_bound(&self, band: &[f64]) -> f64 {
        let (n, w) = (self.n, self.b + 1);
        let mut row = vec![0.0f64; n];
        for j in 0..n {
            row[j] += band[j * w].abs();
            for i in (j + 1)..(j + w).min(n) {
                let a = band[j * w + (i - j)].abs();
                row[i] += a;
                row[j] += a;
            }
        }
        row.into_iter().fold(0.0, f64::max)
    }

    /// A generous bound on `|mu|`: the bound on `K` over the smallest diagonal of `M`.
    pub(super) fn spectral_bound(&self) -> f64 {
        let w = self.b + 1;
        let mdiag = (0..self.n)
            .map(|j| self.m[j * w])
            .fold(f64::INFINITY, f64::min);
        if mdiag > 0.0 {
            self.k_bound / mdiag * 1e3
        } else {
            self.k_bound * 1e12
        }
    }

    /// Splits `[a, b)` (counts `ca`, `cb` below its ends) into brackets that each hold one
    /// eigenvalue no wider than `single_rel` of its ends' size, or a cluster narrower than
    /// `resolution`: `(start, count, end)`.
    pub(super) fn bisect(
        &mut self,
        (a, ca): (f64, usize),
        (b, cb): (f64, usize),
        resolution: f64,
        single_rel: f64,
        out: &mut Vec<(f64, usize, f64)>,
    ) -> Option<()> {
        if cb <= ca {
            return Some(());
        }
        let size = a.abs().max(b.abs());
        let narrow = b - a <= resolution.max(BRACKET_REL * size);
        if narrow || (cb - ca == 1 && b - a <= single_rel * size) {
            out.push((a, cb - ca, b));
            return Some(());
        }
        // geometric steps across decades (the spectrum spreads as the mode number to the
        // fourth), arithmetic ones near zero
        let floor = a.max(resolution);
        let mid = if b > 4.0 * floor {
            (floor * b).sqrt()
        } else {
            0.5 * (a + b)
        };
        let cm = self.count_below(mid)?;
        if cm < ca || cm > cb {
            return None;
        }
        self.bisect((a, ca), (mid, cm), resolution, single_rel, out)?;
        self.bisect((mid, cm), (b, cb), resolution, single_rel, out)
    }

    /// The `count` eigenpairs in `[a, b]` by (block) inverse iteration about its middle,
    /// M-orthogonal to the pairs found before; appended to `values` and `vectors`.
    pub(super) fn vectors_in(
        &mut self,
        a: f64,
        b: f64,
        count: usize,
        values: &mut Vec<f64>,
        vectors: &mut Vec<DVector<f64>>,
    ) -> Option<()> {
        let n = self.n;
        let mut shift = 0.5 * (a + b);
        if self.factor(shift).is_none() {
            // the shift hit an eigenvalue exactly: move it within the bracket
            shift = a + 0.25 * (b - a);
            self.factor(shift)?;
        }
        // earlier vectors close in frequency (a separate bracket, nearly the same mode)
        let gap = 1e-3 * shift.abs().max(b - a);
        let near: Vec<usize> = (0..values.len())
            .filter(|&i| (values[i] - shift).abs() <= gap)
            .collect();
        let mut block: Vec<Vec<f64>> = (0..count)
            .map(|c| {
                let mut s = 0x9E37_79B9_7F4A_7C15u64 ^ ((values.len() + c) as u64 * 0x2545_F491);
                (0..n)
                    .map(|_| {
                        s = s
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
                    })
                    .collect()
            })
            .collect();
        let mut kx = vec![0.0; n];
        let mut rhs = vec![0.0; n];
        let mut accepted = false;
        let mut last = f64::INFINITY;
        let mut mus = vec![0.0; count];
        // M times each near vector, and times each block vector (kept with it: every sweep
        // needs it for the right-hand side, the normalisation and the residual)
        let near_m: Vec<Vec<f64>> = near
            .iter()
            .map(|&e| {
                let mut y = vec![0.0; n];
                self.mul(&self.m, vectors[e].as_slice(), &mut y);
                y
            })
            .collect();
        let mut block_m: Vec<Vec<f64>> = block
            .iter()
            .map(|v| {
                let mut y = vec![0.0; n];
                self.mul(&self.m, v, &mut y);
                y
            })
            .collect();
        for sweep in 0..MAX_SWEEPS {
            for (v, mv) in block.iter_mut().zip(&block_m) {
                rhs.copy_from_slice(mv);
                self.solve(&mut rhs);
                v.copy_from_slice(&rhs);
            }
            // M-orthonormalise against the near earlier vectors and within the block
            for i in 0..count {
                for (&e, me) in near.iter().zip(&near_m) {
                    let ev = vectors[e].as_slice();
                    let d: f64 = block[i].iter().zip(me).map(|(x, y)| x * y).sum();
                    block[i].iter_mut().zip(ev).for_each(|(x, y)| *x -= d * y);
                }
                for j in 0..i {
                    let d: f64 = block[i].iter().zip(&block_m[j]).map(|(x, y)| x * y).sum();
                    let (head, tail) = block.split_at_mut(i);
                    tail[0]
                        .iter_mut()
                        .zip(&head[j])
                        .for_each(|(x, y)| *x -= d * y);
                }
                let (bv, bm) = (&block[i], &mut block_m[i]);
                self.mul(&self.m, bv, bm);
                let nn: f64 = bv.iter().zip(bm.iter()).map(|(x, y)| x * y).sum();
                if nn.is_nan() || nn <= 0.0 || nn.is_infinite() {
                    return None;
                }
                let s = 1.0 / nn.sqrt();
                block[i].iter_mut().for_each(|x| *x *= s);
                block_m[i].iter_mut().for_each(|x| *x *= s);
            }
            // Rayleigh-Ritz within the block (a cluster's vectors are any basis of it)
            if count > 1 {
                let mut kr = DMatrix::zeros(count, count);
                let mut mr = DMatrix::zeros(count, count);
                for j in 0..count {
                    self.mul(&self.k, &block[j], &mut kx);
                    for i in 0..count {
                        kr[(i, j)] = block[i].iter().zip(&kx).map(|(x, y)| x * y).sum();
                        mr[(i, j)] = block[i].iter().zip(&block_m[j]).map(|(x, y)| x * y).sum();
                    }
                }
                let small = symmetric_generalized(
                    &((&kr + kr.transpose()) * 0.5),
                    &((&mr + mr.transpose()) * 0.5),
                )
                .ok()?;
                let rotate = |vs: &[Vec<f64>]| -> Vec<Vec<f64>> {
                    (0..count)
                        .map(|c| {
                            (0..n)
                                .map(|r| (0..count).map(|i| vs[i][r] * small.vectors[(i, c)]).sum())
                                .collect()
                        })
                        .collect()
                };
                block = rotate(&block);
                block_m = rotate(&block_m);
            }
            // residuals
            let mut worst = 0.0f64;
            for (c, (v, mx)) in block.iter().zip(&block_m).enumerate() {
                self.mul(&self.k, v, &mut kx);
                let xkx: f64 = v.iter().zip(&kx).map(|(x, y)| x * y).sum();
                let xmx: f64 = v.iter().zip(mx).map(|(x, y)| x * y).sum();
                let mu = xkx / xmx;
                mus[c] = mu;
                let r: f64 = kx
                    .iter()
                    .zip(mx)
                    .map(|(k, m)| (k - mu * m).powi(2))
                    .sum::<f64>()
                    .sqrt();
                // against |K x|, or the stiffness' size for a rigid-body mode (K x = 0)
                let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
                let scale = norm(&kx)
                    .max(mu.abs() * norm(mx))
                    .max(1e-6 * self.k_bound * norm(v));
                worst = worst.max(if scale > 0.0 { r / scale } else { 0.0 });
            }
            if worst <= RESIDUAL_REL || (worst <= RESIDUAL_STALLED_REL && worst > 0.5 * last) {
                accepted = true;
                break;
            }
            last = worst;
            // a lone eigenvalue: shift to the Rayleigh quotient (its error is the square of the
            // vector's), which the bracket still holds, and iterate about it
            if count == 1 && RAYLEIGH_SWEEPS.contains(&sweep) && mus[0] > a && mus[0] < b {
                if self.factor(mus[0]).is_some() {
                    shift = mus[0];
                } else {
                    self.factor(shift)?;
                }
            }
        }
        if !accepted {
            return None;
        }
        // each value must lie in its bracket (up to the residual's reach)
        let slack = 1e-6 * a.abs().max(b.abs()).max(b - a);
        if mus.iter().any(|&mu| mu < a - slack || mu > b + slack) {
            return None;
        }
        let mut idx: Vec<usize> = (0..count).collect();
        idx.sort_by(|&i, &j| mus[i].total_cmp(&mus[j]));
        for i in idx {
            values.push(mus[i]);
            vectors.push(DVector::from_vec(block[i].clone()));
        }
        Some(())
    }
}
