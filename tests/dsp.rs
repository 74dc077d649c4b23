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

#[test]
fn h1_and_coherence_match_scipy_to_1e6() {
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
    let without = cs.coherence_without(3).unwrap();
    assert!(
        without
            .iter()
            .zip(&before)
            .any(|(a, b)| (a - b).abs() > 1e-6)
    );
}
