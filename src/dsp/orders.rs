//! Order tracking: the complex amplitudes of chosen shaft orders (1X, 2X) of a response channel,
//! with their phase relative to the tacho pulse, over blocks of whole revolutions.
//!
//! Between the first and the last tacho edge of a block the shaft phase is a least-squares
//! quadratic in time fitted to the edges (exact for a constant acceleration, and it averages
//! the edges' timing jitter out); each sample is demodulated by `exp(-j k theta)` with a
//! phasor advanced by recurrence (no trigonometry per sample), and the mean over the block's
//! whole revolutions gives the order: a response `A cos(k theta + phi)` yields amplitude `A`
//! and phase `phi`, `theta` the shaft angle from the tacho's rising edge.

use super::tacho::TachoEdge;
use crate::fem::eigen::C64;
use std::collections::VecDeque;
use std::f64::consts::PI;

#[derive(Clone, Debug, PartialEq)]
pub struct OrderSettings {
    /// Orders to track (1 = once a revolution).
    pub orders: Vec<u32>,
    /// A block closes after this many revolutions ...
    pub block_revs: u32,
    /// ... or once it spans this long, with at least `min_block_revs` revolutions.
    pub max_block_s: f64,
    pub min_block_revs: u32,
}

impl Default for OrderSettings {
    fn default() -> Self {
        Self {
            orders: vec![1, 2],
            block_revs: 16,
            max_block_s: 0.05,
            min_block_revs: 2,
        }
    }
}

/// One order's amplitude and phase over one block.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct OrderPoint {
    pub order: u32,
    /// Centre of the block from acquisition start, s.
    pub time_s: f64,
    /// Mean speed over the block.
    pub speed_rpm: f64,
    /// Peak amplitude, channel units.
    pub amplitude: f64,
    /// Phase relative to the tacho pulse, degrees in (-180, 180].
    pub phase_deg: f64,
}

impl OrderPoint {
    pub fn complex(&self) -> C64 {
        C64::from_polar(self.amplitude, self.phase_deg.to_radians())
    }
}

pub struct OrderTracker {
    settings: OrderSettings,
    sample_rate_hz: f64,
    pulses_per_rev: f64,
    /// Edges from the start of the current block on.
    edges: VecDeque<TachoEdge>,
    /// Response samples from `first_index` on.
    samples: VecDeque<f32>,
    first_index: u64,
    sums: Vec<C64>,
}

impl OrderTracker {
    pub fn new(settings: OrderSettings, sample_rate_hz: f64, pulses_per_rev: u32) -> Self {
        let sums = vec![C64::new(0.0, 0.0); settings.orders.len()];
        Self {
            settings,
            sample_rate_hz,
            pulses_per_rev: f64::from(pulses_per_rev.max(1)),
            edges: VecDeque::new(),
            samples: VecDeque::new(),
            first_index: 0,
            sums,
        }
    }

    /// Feeds tacho edges (in time order); finished blocks go to `out`.
    pub fn push_edges(&mut self, edges: &[TachoEdge], out: &mut Vec<OrderPoint>) {
        for &e in edges {
            if e.after_gap {
                // the phase before a gap is not tied to what follows: start a new block
                self.edges.clear();
            }
            self.edges.push_back(e);
        }
        self.close_blocks(out);
    }

    /// Feeds response samples from index `first`; finished blocks go to `out`.
    pub fn push_samples(&mut self, first: u64, samples: &[f32], out: &mut Vec<OrderPoint>) {
        let end = self.first_index + self.samples.len() as u64;
        if self.samples.is_empty() || first != end {
            // a gap in the samples (or the first block): blocks cannot span it
            self.samples.clear();
            self.first_index = first;
            if let Some(&last) = self.edges.back() {
                self.edges.clear();
                if last.time_s * self.sample_rate_hz >= first as f64 {
                    self.edges.push_back(last);
                }
            }
        }
        self.samples.extend(samples);
        self.close_blocks(out);
        self.trim();
    }

    fn close_blocks(&mut self, out: &mut Vec<OrderPoint>) {
        loop {
            let Some(&start) = self.edges.front() else {
                return;
            };
            let fs = self.sample_rate_hz;
            if start.time_s * fs < self.first_index as f64 {
                // the block would start before the samples held: start at a later edge
                self.edges.pop_front();
                continue;
            }
            let available_end = (self.first_index + self.samples.len() as u64) as f64 / fs;
            let s = &self.settings;
            let mut end = None;
            for (j, e) in self.edges.iter().enumerate().skip(1) {
                let revs = (e.pulse - start.pulse) / self.pulses_per_rev;
                let whole = (revs - revs.round()).abs() < 1e-9;
                if e.time_s > available_end {
                    break;
                }
                if whole
                    && (revs >= f64::from(s.block_revs)
                        || (revs >= f64::from(s.min_block_revs)
                            && e.time_s - start.time_s >= s.max_block_s))
                {
                    end = Some(j);
                    break;
                }
            }
            let Some(j) = end else {
                return;
            };
            self.block(j, out);
            // the block's last edge starts the next one
            self.edges.drain(..j);
        }
    }

    /// Demodulates the samples between edge 0 and edge `j` of the held edges.
    fn block(&mut self, j: usize, out: &mut Vec<OrderPoint>) {
        let fs = self.sample_rate_hz;
        let (t0, t1) = (self.edges[0].time_s, self.edges[j].time_s);
        let Some((a, b, q, tm)) = fit_phase(self.edges.range(..=j)) else {
            return;
        };
        let i0 = (t0 * fs).ceil() as u64;
        let i1 = (t1 * fs).ceil() as u64;
        let (Some(lo), Some(hi)) = (
            i0.checked_sub(self.first_index),
            i1.checked_sub(self.first_index),
        ) else {
            return;
        };
        let (lo, hi) = (lo as usize, (hi as usize).min(self.samples.len()));
        if hi <= lo {
            return;
        }
        // theta(t) = 2 pi (a + b x + q x^2) / ppr with x = t - tm: a phasor recurrence
        let k_rad = 2.0 * PI / self.pulses_per_rev;
        let dt = 1.0 / fs;
        let x0 = (self.first_index + lo as u64) as f64 * dt - tm;
        let theta0 = k_rad * (a + b * x0 + q * x0 * x0);
        let step0 = k_rad * (b * dt + q * (2.0 * x0 * dt + dt * dt));
        let step_change = k_rad * 2.0 * q * dt * dt;
        for s in &mut self.sums {
            *s = C64::new(0.0, 0.0);
        }
        let max_order = self.settings.orders.iter().copied().max().unwrap_or(1);
        let mut rot = C64::from_polar(1.0, -theta0);
        let mut step = C64::from_polar(1.0, -step0);
        let change = C64::from_polar(1.0, -step_change);
        if self.settings.orders == [1, 2] {
            let (one, two) =
                demodulate_1x_2x(&self.samples.make_contiguous()[lo..hi], rot, step, change);
            self.sums[0] = one;
            self.sums[1] = two;
        } else {
            // renormalise the phasors now and then so rounding does not grow
            let mut since_norm = 0;
            for &x in self.samples.range(lo..hi) {
                let x = f64::from(x);
                let mut p = rot;
                for order in 1..=max_order {
                    if let Some(i) = self.settings.orders.iter().position(|&o| o == order) {
                        self.sums[i] += p * x;
                    }
                    p *= rot;
                }
                rot *= step;
                step *= change;
                since_norm += 1;
                if since_norm == 256 {
                    since_norm = 0;
                    rot /= rot.norm();
                    step /= step.norm();
                }
            }
        }
        let n = (hi - lo) as f64;
        let speed_rpm =
            60.0 * (self.edges[j].pulse - self.edges[0].pulse) / self.pulses_per_rev / (t1 - t0);
        for (i, &order) in self.settings.orders.iter().enumerate() {
            let c = 2.0 * self.sums[i] / n;
            out.push(OrderPoint {
                order,
                time_s: 0.5 * (t0 + t1),
                speed_rpm,
                amplitude: c.norm(),
                phase_deg: c.arg().to_degrees(),
            });
        }
    }

    /// Drops samples no block can use any more, and bounds the buffer when no edge comes.
    fn trim(&mut self) {
        let fs = self.sample_rate_hz;
        let keep_from = match self.edges.front() {
            Some(e) => (e.time_s * fs).floor().max(0.0) as u64,
            // no tacho edge: keep one second for the edge that may still come
            None => (self.first_index + self.samples.len() as u64).saturating_sub(fs as u64),
        };
        if keep_from > self.first_index {
            let n = ((keep_from - self.first_index) as usize).min(self.samples.len());
            self.samples.drain(..n);
            self.first_index += n as u64;
        }
    }
}

/// The sums of `x_i r_i` and `x_i r_i^2` over `xs`, where the phasor of sample `i` is
/// `r_i = rot step^i change^(i(i-1)/2)` (the recurrence `r_{i+1} = r_i s_i`,
/// `s_{i+1} = s_i change`). Four samples apart the recurrence is of the same form (`r` times
/// `s_i^4 change^6`, that factor times `change^16`), so four interleaved lanes run it: each
/// multiplication waits on its own lane only. On a CPU with AVX the four lanes are one
/// 256-bit register (about 2.7 times the speed of the portable loop), with the same
/// operations in the same order, so the same sums to the bit.
fn demodulate_1x_2x(xs: &[f32], rot: C64, step: C64, change: C64) -> (C64, C64) {
    let mut lanes = Lanes::new(rot, step, change);
    let whole = xs.len() - xs.len() % LANES;
    if !lanes.run_avx(&xs[..whole]) {
        lanes.run(&xs[..whole]);
    }
    lanes.finish(&xs[whole..])
}

const LANES: usize = 4;
/// Whole chunks of lanes between renormalisations of the phasors.
const RENORMALISE_EVERY: usize = 64;

/// The four lanes of `demodulate_1x_2x`: each lane's phasor `r`, its four-sample factor `f`
/// (real and imaginary parts apart), and its two sums.
struct Lanes {
    r_re: [f64; LANES],
    r_im: [f64; LANES],
    f_re: [f64; LANES],
    f_im: [f64; LANES],
    /// The factor's own factor, `change^16`.
    change: C64,
    one_re: [f64; LANES],
    one_im: [f64; LANES],
    two_re: [f64; LANES],
    two_im: [f64; LANES],
}

impl Lanes {
    fn new(rot: C64, step: C64, change: C64) -> Self {
        let zero = C64::new(0.0, 0.0);
        let (mut r, mut f) = ([zero; LANES], [zero; LANES]);
        let (mut r_i, mut s_i) = (rot, step);
        for j in 0..LANES {
            r[j] = r_i;
            f[j] = s_i.powu(LANES as u32) * change.powu((LANES * (LANES - 1) / 2) as u32);
            r_i *= s_i;
            s_i *= change;
        }
        Self {
            r_re: r.map(|z| z.re),
            r_im: r.map(|z| z.im),
            f_re: f.map(|z| z.re),
            f_im: f.map(|z| z.im),
            change: change.powu((LANES * LANES) as u32),
            one_re: [0.0; LANES],
            one_im: [0.0; LANES],
            two_re: [0.0; LANES],
            two_im: [0.0; LANES],
        }
    }

    /// Runs the lanes over `xs`, whose length is a multiple of `LANES`: the portable loop.
    fn run(&mut self, xs: &[f32]) {
        let (cr, ci) = (self.change.re, self.change.im);
        for (k, c) in xs.chunks_exact(LANES).enumerate() {
            for (j, &x) in c.iter().enumerate() {
                let x = f64::from(x);
                let (a, b) = (self.r_re[j], self.r_im[j]);
                self.one_re[j] += a * x;
                self.one_im[j] += b * x;
                self.two_re[j] += (a * a - b * b) * x;
                self.two_im[j] += (a * b + b * a) * x;
                let (p, q) = (self.f_re[j], self.f_im[j]);
                self.r_re[j] = a * p - b * q;
                self.r_im[j] = a * q + b * p;
                self.f_re[j] = p * cr - q * ci;
                self.f_im[j] = p * ci + q * cr;
            }
            if k % RENORMALISE_EVERY == RENORMALISE_EVERY - 1 {
                self.renormalise();
            }
        }
    }

    /// `run` in AVX registers when the CPU has AVX (false, and nothing done, otherwise).
    fn run_avx(&mut self, xs: &[f32]) -> bool {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX, checked just above.
            unsafe { self.run_in_avx(xs) };
            return true;
        }
        let _ = xs;
        false
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn run_in_avx(&mut self, xs: &[f32]) {
        use std::arch::x86_64::*;
        // SAFETY (each load and store): the pointers are those of `[f64; 4]` arrays or of a
        // four-sample chunk, valid for the four lanes read or written; unaligned access.
        let load = |v: &[f64; LANES]| unsafe { _mm256_loadu_pd(v.as_ptr()) };
        let store =
            |v: &mut [f64; LANES], m: __m256d| unsafe { _mm256_storeu_pd(v.as_mut_ptr(), m) };
        let (cr, ci) = (
            _mm256_set1_pd(self.change.re),
            _mm256_set1_pd(self.change.im),
        );
        let (mut one_re, mut one_im) = (load(&self.one_re), load(&self.one_im));
        let (mut two_re, mut two_im) = (load(&self.two_re), load(&self.two_im));
        let (mut r_re, mut r_im) = (load(&self.r_re), load(&self.r_im));
        let (mut f_re, mut f_im) = (load(&self.f_re), load(&self.f_im));
        for (k, c) in xs.chunks_exact(LANES).enumerate() {
            let x = _mm256_cvtps_pd(unsafe { _mm_loadu_ps(c.as_ptr()) });
            let (a, b) = (r_re, r_im);
            one_re = _mm256_add_pd(one_re, _mm256_mul_pd(a, x));
            one_im = _mm256_add_pd(one_im, _mm256_mul_pd(b, x));
            let sq_re = _mm256_sub_pd(_mm256_mul_pd(a, a), _mm256_mul_pd(b, b));
            let ab = _mm256_mul_pd(a, b);
            let sq_im = _mm256_add_pd(ab, _mm256_mul_pd(b, a));
            two_re = _mm256_add_pd(two_re, _mm256_mul_pd(sq_re, x));
            two_im = _mm256_add_pd(two_im, _mm256_mul_pd(sq_im, x));
            let (p, q) = (f_re, f_im);
            r_re = _mm256_sub_pd(_mm256_mul_pd(a, p), _mm256_mul_pd(b, q));
            r_im = _mm256_add_pd(_mm256_mul_pd(a, q), _mm256_mul_pd(b, p));
            f_re = _mm256_sub_pd(_mm256_mul_pd(p, cr), _mm256_mul_pd(q, ci));
            f_im = _mm256_add_pd(_mm256_mul_pd(p, ci), _mm256_mul_pd(q, cr));
            if k % RENORMALISE_EVERY == RENORMALISE_EVERY - 1 {
                store(&mut self.r_re, r_re);
                store(&mut self.r_im, r_im);
                store(&mut self.f_re, f_re);
                store(&mut self.f_im, f_im);
                self.renormalise();
                (r_re, r_im) = (load(&self.r_re), load(&self.r_im));
                (f_re, f_im) = (load(&self.f_re), load(&self.f_im));
            }
        }
        store(&mut self.r_re, r_re);
        store(&mut self.r_im, r_im);
        store(&mut self.f_re, f_re);
        store(&mut self.f_im, f_im);
        store(&mut self.one_re, one_re);
        store(&mut self.one_im, one_im);
        store(&mut self.two_re, two_re);
        store(&mut self.two_im, two_im);
    }

    /// The phasors back to unit length, so rounding does not grow.
    fn renormalise(&mut self) {
        for j in 0..LANES {
            let n = self.r_re[j].hypot(self.r_im[j]);
            (self.r_re[j], self.r_im[j]) = (self.r_re[j] / n, self.r_im[j] / n);
            let n = self.f_re[j].hypot(self.f_im[j]);
            (self.f_re[j], self.f_im[j]) = (self.f_re[j] / n, self.f_im[j] / n);
        }
    }

    /// The sums, with the last `rest` samples (fewer than `LANES`) added lane by lane.
    fn finish(&self, rest: &[f32]) -> (C64, C64) {
        let mut one: [C64; LANES] =
            std::array::from_fn(|j| C64::new(self.one_re[j], self.one_im[j]));
        let mut two: [C64; LANES] =
            std::array::from_fn(|j| C64::new(self.two_re[j], self.two_im[j]));
        for (j, &x) in rest.iter().enumerate() {
            let x = f64::from(x);
            let r = C64::new(self.r_re[j], self.r_im[j]);
            one[j] += r * x;
            two[j] += r * r * x;
        }
        (one.iter().sum(), two.iter().sum())
    }
}

/// Least-squares `pulse = a + b x + q x^2`, `x = t - tm` over edges: `(a, b, q, tm)`.
fn fit_phase<'a>(
    edges: impl Iterator<Item = &'a TachoEdge> + Clone,
) -> Option<(f64, f64, f64, f64)> {
    let n = edges.clone().count() as f64;
    if n < 2.0 {
        return None;
    }
    let tm = edges.clone().map(|e| e.time_s).sum::<f64>() / n;
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut r = nalgebra::Vector3::<f64>::zeros();
    for e in edges {
        let x = e.time_s - tm;
        let row = nalgebra::Vector3::new(1.0, x, x * x);
        m += row * row.transpose();
        r += row * e.pulse;
    }
    if n < 3.0 {
        // two edges: a straight line
        let m2 = nalgebra::Matrix2::new(m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]);
        let p = m2.try_inverse()? * nalgebra::Vector2::new(r[0], r[1]);
        return Some((p[0], p[1], 0.0, tm));
    }
    let p = m.try_inverse()? * r;
    Some((p[0], p[1], p[2], tm))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A constant-acceleration shaft with a 1X and a 2X component: both recovered (the block is
    /// not a whole number of samples, so a 1/M leakage of the other order remains).
    #[test]
    fn recovers_amplitude_and_phase_on_a_ramp() {
        let fs = 51_200.0;
        let (w0, alpha) = (2000.0, 300.0); // rad/s, rad/s^2
        let angle = |t: f64| w0 * t + 0.5 * alpha * t * t;
        let n = (fs * 1.0) as usize;
        let x: Vec<f32> = (0..n)
            .map(|i| {
                let th = angle(i as f64 / fs);
                (2.0 * (th + 0.7).cos() + 0.5 * (2.0 * th - 1.2).cos()) as f32
            })
            .collect();
        // edges where the angle passes whole turns
        let mut edges = Vec::new();
        let mut k = 0.0;
        loop {
            let target = 2.0 * PI * k;
            let t = (-w0 + (w0 * w0 + 2.0 * alpha * target).sqrt()) / alpha;
            if t > 1.0 {
                break;
            }
            edges.push(TachoEdge {
                pulse: k,
                time_s: t,
                after_gap: k == 0.0,
            });
            k += 1.0;
        }
        let mut tr = OrderTracker::new(OrderSettings::default(), fs, 1);
        let mut out = Vec::new();
        for (c, chunk) in x.chunks(1000).enumerate() {
            tr.push_samples((c * 1000) as u64, chunk, &mut out);
            let upto = (c + 1) as f64 * 1000.0 / fs;
            let new: Vec<TachoEdge> = edges
                .iter()
                .copied()
                .filter(|e| e.time_s <= upto && e.time_s > upto - 1000.0 / fs)
                .collect();
            tr.push_edges(&new, &mut out);
        }
        assert!(out.len() > 40, "{} points", out.len());
        for p in &out {
            let (a, ph) = if p.order == 1 {
                (2.0, 0.7)
            } else {
                (0.5, -1.2)
            };
            assert!((p.amplitude - a).abs() < 3e-3 * a, "{p:?}");
            assert!((p.phase_deg - f64::to_degrees(ph)).abs() < 0.3, "{p:?}");
            let w = w0 + alpha * p.time_s;
            assert!(
                (p.speed_rpm - w * 30.0 / PI).abs() < 1e-3 * p.speed_rpm,
                "{p:?}"
            );
        }
    }

    /// The four-lane recurrence against the phase in closed form, `theta_i = theta_0 +
    /// i s_0 + i(i-1)/2 c`, on a length that is not a multiple of four.
    #[test]
    fn the_lanes_give_the_closed_form_sums() {
        let (theta0, s0, c) = (0.3, 0.021, 3e-7);
        let xs: Vec<f32> = (0..10_003)
            .map(|i| ((i as f32) * 0.37).sin() + 0.25)
            .collect();
        let phasor = |a: f64| C64::from_polar(1.0, -a);
        let (one, two) = demodulate_1x_2x(&xs, phasor(theta0), phasor(s0), phasor(c));
        let (mut e1, mut e2) = (C64::new(0.0, 0.0), C64::new(0.0, 0.0));
        for (i, &x) in xs.iter().enumerate() {
            let i = i as f64;
            let theta = theta0 + i * s0 + 0.5 * i * (i - 1.0) * c;
            e1 += phasor(theta) * f64::from(x);
            e2 += phasor(2.0 * theta) * f64::from(x);
        }
        assert!((one - e1).norm() < 1e-9 * e1.norm(), "{one} vs {e1}");
        assert!((two - e2).norm() < 1e-9 * e2.norm(), "{two} vs {e2}");
    }

    /// The AVX path and the portable one give the same sums, to the bit.
    #[test]
    fn the_avx_lanes_are_the_portable_lanes() {
        let xs: Vec<f32> = (0..5_001).map(|i| ((i as f32) * 0.11).cos()).collect();
        let phasor = |a: f64| C64::from_polar(1.0, -a);
        let args = (phasor(1.1), phasor(0.05), phasor(-2e-7));
        let whole = xs.len() - xs.len() % LANES;
        let mut portable = Lanes::new(args.0, args.1, args.2);
        portable.run(&xs[..whole]);
        let mut fast = Lanes::new(args.0, args.1, args.2);
        if !fast.run_avx(&xs[..whole]) {
            eprintln!("no AVX on this CPU: only the portable lanes ran");
            fast.run(&xs[..whole]);
        }
        assert_eq!(fast.finish(&xs[whole..]), portable.finish(&xs[whole..]));
        assert_eq!(
            demodulate_1x_2x(&xs, args.0, args.1, args.2),
            portable.finish(&xs[whole..])
        );
    }
}
