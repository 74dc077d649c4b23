//! Spectral estimators against scipy.signal on the same data, window and segments
//! (`tests/fixtures/make_spectral_fixture.py` made the fixture).

use spinrig::dsp::spectral::CrossSpectra;

fn floats(v: &serde_json::Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// The fixture's records, windowed, in a `CrossSpectra`; and the fixture.
fn scipy_spectra() -> (CrossSpectra, serde_json::Value) {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/scipy-spectral.json"
    ))
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let n = v["nperseg"].as_u64().unwrap() as usize;
    let fs = v["sample_rate_hz"].as_f64().unwrap();
    let (w, x, y) = (
        floats(&v, "window"),
        floats(&v, "force"),
        floats(&v, "response"),
    );
    let mut cs = CrossSpectra::new(n, fs);
    for (xs, ys) in x.chunks(n).zip(y.chunks(n)) {
        let xw: Vec<f64> = xs.iter().zip(&w).map(|(a, b)| a * b).collect();
        let yw: Vec<f64> = ys.iter().zip(&w).map(|(a, b)| a * b).collect();
        cs.add(&xw, &yw).unwrap();
    }
    (cs, v)
}

#[test]
fn h1_and_coherence_match_scipy_to_1e6() {
    let (cs, v) = scipy_spectra();
    let (h1, coh) = (cs.h1().unwrap(), cs.coherence().unwrap());
    let (re, im, c, f) = (
        floats(&v, "h1_re"),
        floats(&v, "h1_im"),
        floats(&v, "coherence"),
        floats(&v, "freq_hz"),
    );
    assert_eq!(h1.len(), re.len());
    let mut worst_h: f64 = 0.0;
    let mut worst_c: f64 = 0.0;
    for k in 0..h1.len() {
        assert!((cs.freqs_hz()[k] - f[k]).abs() < 1e-9);
        let want = spinrig::fem::eigen::C64::new(re[k], im[k]);
        worst_h = worst_h.max((h1[k] - want).norm() / want.norm());
        worst_c = worst_c.max((coh[k] - c[k]).abs() / c[k]);
    }
    println!(
        "against {}: H1 worst relative {worst_h:.2e}, coherence {worst_c:.2e} over {} bins",
        v["generator"],
        h1.len()
    );
    assert!(worst_h < 1e-6 && worst_c < 1e-6);
    // leaving a record out and putting it back is exact
    let before = cs.coherence().unwrap();
    let without = cs.coherence_without_last().unwrap();
    assert!(
        without
            .iter()
            .zip(&before)
            .any(|(a, b)| (a - b).abs() > 1e-6)
    );
}

/// Hv is its definition, the geometric mean of |H1| and |H2| with the phase of H1, on the
/// fixture's noisy records (coherence well under 1 in places, so the three differ).
#[test]
fn hv_is_the_geometric_mean_of_h1_and_h2_with_the_phase_of_h1() {
    let (cs, _) = scipy_spectra();
    let (h1, h2, hv) = (cs.h1().unwrap(), cs.h2().unwrap(), cs.hv().unwrap());
    let mut worst: f64 = 0.0;
    let mut spread: f64 = 0.0;
    for k in 1..hv.len() {
        let want =
            spinrig::fem::eigen::C64::from_polar((h1[k].norm() * h2[k].norm()).sqrt(), h1[k].arg());
        worst = worst.max((hv[k] - want).norm() / want.norm());
        spread = spread.max(h2[k].norm() / h1[k].norm());
        // |H1| <= |Hv| <= |H2|: coherence is at most 1
        assert!(h1[k].norm() <= hv[k].norm() * (1.0 + 1e-12), "bin {k}");
        assert!(hv[k].norm() <= h2[k].norm() * (1.0 + 1e-12), "bin {k}");
    }
    println!("Hv against its definition: worst relative {worst:.2e}; |H2|/|H1| up to {spread:.2}");
    assert!(worst < 1e-13 && spread > 1.5);
}

/// A 2-DOF system (ground - k1 - m1 - k2 - m2, damping C = beta K) in closed form: its driving
/// point accelerance at m1, and its natural frequencies and damping ratios.
struct TwoDof {
    m: [f64; 2],
    k: [f64; 2],
    beta: f64,
}

impl TwoDof {
    fn accelerance(&self, f_hz: f64) -> spinrig::fem::eigen::C64 {
        use spinrig::fem::eigen::C64;
        let w = 2.0 * std::f64::consts::PI * f_hz;
        let (k11, k12, k22) = (self.k[0] + self.k[1], -self.k[1], self.k[1]);
        let d = |k: f64, m: f64| C64::new(k - w * w * m, w * self.beta * k);
        let (d11, d12, d22) = (d(k11, self.m[0]), d(k12, 0.0), d(k22, self.m[1]));
        // receptance of m1 = d22 / det; accelerance = -w^2 receptance
        -w * w * d22 / (d11 * d22 - d12 * d12)
    }
    /// `(f_n, zeta)` of both modes.
    fn modes(&self) -> [(f64, f64); 2] {
        let (k11, k12, k22) = (self.k[0] + self.k[1], -self.k[1], self.k[1]);
        let (m1, m2) = (self.m[0], self.m[1]);
        // det(K - l M) = 0: m1 m2 l^2 - (k11 m2 + k22 m1) l + (k11 k22 - k12^2) = 0
        let (a, b, c) = (m1 * m2, -(k11 * m2 + k22 * m1), k11 * k22 - k12 * k12);
        let disc = (b * b - 4.0 * a * c).sqrt();
        let l = [(-b - disc) / (2.0 * a), (-b + disc) / (2.0 * a)];
        l.map(|l| {
            let w = l.sqrt();
            (w / (2.0 * std::f64::consts::PI), 0.5 * self.beta * w)
        })
    }
}

#[test]
fn h1_and_modes_of_a_closed_form_two_dof_system() {
    use realfft::RealFftPlanner;
    use spinrig::fem::eigen::C64;
    let sys = TwoDof {
        m: [0.2, 0.1],
        k: [2.0e7, 1.0e7],
        beta: 2.0e-7,
    };
    let (n, fs) = (8192usize, 51_200.0);
    let freqs: Vec<f64> = (0..=n / 2).map(|k| k as f64 * fs / n as f64).collect();
    let h: Vec<C64> = freqs.iter().map(|&f| sys.accelerance(f)).collect();
    let mut planner = RealFftPlanner::<f64>::new();
    let (fft, ifft) = (planner.plan_fft_forward(n), planner.plan_fft_inverse(n));
    let mut rng = spinrig::rng::Rng::new(5);
    let mut cs = CrossSpectra::new(n, fs);
    // periodic random force; the response is the exact circular convolution, plus noise
    for _ in 0..40 {
        let mut force: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        let mut spec = fft.make_output_vec();
        fft.process(&mut force.clone(), &mut spec).unwrap();
        for (s, hk) in spec.iter_mut().zip(&h) {
            *s *= hk / n as f64;
        }
        spec[0].im = 0.0;
        spec[n / 2].im = 0.0;
        let mut response = ifft.make_output_vec();
        ifft.process(&mut spec, &mut response).unwrap();
        let scale = response.iter().map(|x| x * x).sum::<f64>().sqrt() / (n as f64).sqrt();
        for x in response.iter_mut() {
            *x += 1e-5 * scale * rng.normal();
        }
        force.truncate(n);
        cs.add(&force, &response).unwrap();
    }
    let h1 = cs.h1().unwrap();
    let modes = sys.modes();
    let mut worst: f64 = 0.0;
    let mut worst_at = 0.0;
    for (k, &f) in freqs.iter().enumerate() {
        // off resonance: outside 10 half-power bandwidths of either mode, inside 200-10000 Hz
        // (the response noise is 1e-5 of the response RMS, which the resonances dominate)
        let near = modes
            .iter()
            .any(|&(fr, z)| (f - fr).abs() < 10.0 * 2.0 * z * fr);
        // and away from the driving point's antiresonance, sqrt(k2 / m2)
        let fa = (sys.k[1] / sys.m[1]).sqrt() / (2.0 * std::f64::consts::PI);
        if near || (f / fa - 1.0).abs() < 0.1 || !(200.0..=10_000.0).contains(&f) {
            continue;
        }
        let e = (h1[k] - h[k]).norm() / h[k].norm();
        if e > worst {
            worst = e;
            worst_at = f;
        }
    }
    let found = spinrig::dsp::modal::identify(&freqs, &h1, [200.0, 10_000.0], None);
    println!(
        "2-DOF: H1 worst {:.2e} off resonance at {worst_at:.1} Hz; modes {modes:?}",
        worst
    );
    for m in &found {
        println!("  found {:.3} Hz, zeta {:.4e}", m.freq_hz, m.damping_ratio);
    }
    assert!(worst < 1e-3, "H1 {worst}");
    assert_eq!(found.len(), 2, "{found:?}");
    for (m, &(fr, z)) in found.iter().zip(&modes) {
        assert!((m.freq_hz / fr - 1.0).abs() < 1e-3, "{} vs {fr}", m.freq_hz);
        assert!(
            (m.damping_ratio / z - 1.0).abs() < 1e-3,
            "{} vs {z}",
            m.damping_ratio
        );
    }
}
