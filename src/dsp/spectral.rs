//! Cross-spectral FRF estimation from records of a force and a response: auto and cross
//! spectra averaged over records, H1 = G_fx / G_ff, H2 = G_xx / G_xf, Hv (the geometric mean:
//! |Hv| = sqrt(|H1| |H2|), the phase of H1) and the ordinary coherence
//! |G_fx|^2 / (G_ff G_xx). Each record's spectra are kept, so one record can be left out (a
//! single record's coherence is 1 by construction: hits are judged by what they do to the
//! average).
//!
//! The caller windows the records; one FFT plan and its buffers serve every record. Spectra
//! are one-sided and unscaled: the scale cancels in H1, H2, Hv and the coherence.

use crate::fem::eigen::C64;
use realfft::{RealFftPlanner, RealToComplex};
use std::sync::Arc;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SpectralError {
    #[error("record of {got} samples, the estimator takes {want}")]
    Length { got: usize, want: usize },
    #[error("no record in the average")]
    Empty,
}

/// One record's spectra.
#[derive(Clone, Debug)]
struct RecordSpectra {
    force: Vec<C64>,
    response: Vec<C64>,
}

/// Averaged auto and cross spectra of force and response records: the sums, and the last
/// record's spectra (to take it out again), so that memory does not grow with the records.
pub struct CrossSpectra {
    len: usize,
    sample_rate_hz: f64,
    fft: Arc<dyn RealToComplex<f64>>,
    scratch_in: Vec<f64>,
    scratch_out: Vec<C64>,
    /// Records in the sums.
    count: usize,
    /// The last record added, while it is in the sums.
    last: Option<RecordSpectra>,
    g_ff: Vec<f64>,
    g_xx: Vec<f64>,
    g_fx: Vec<C64>,
}

impl CrossSpectra {
    /// An estimator for records of `len` samples.
    pub fn new(len: usize, sample_rate_hz: f64) -> Self {
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(len);
        let bins = len / 2 + 1;
        Self {
            len,
            sample_rate_hz,
            scratch_in: fft.make_input_vec(),
            scratch_out: fft.make_output_vec(),
            fft,
            count: 0,
            last: None,
            g_ff: vec![0.0; bins],
            g_xx: vec![0.0; bins],
            g_fx: vec![C64::new(0.0, 0.0); bins],
        }
    }

    pub fn bins(&self) -> usize {
        self.len / 2 + 1
    }

    /// Frequency of each bin, Hz.
    pub fn freqs_hz(&self) -> Vec<f64> {
        (0..self.bins())
            .map(|k| k as f64 * self.sample_rate_hz / self.len as f64)
            .collect()
    }

    pub fn count(&self) -> usize {
        self.count
    }

    fn spectrum(&mut self, x: &[f64]) -> Result<Vec<C64>, SpectralError> {
        if x.len() != self.len {
            return Err(SpectralError::Length {
                got: x.len(),
                want: self.len,
            });
        }
        self.scratch_in.copy_from_slice(x);
        // the lengths match the plan, so the FFT cannot fail
        let _ = self
            .fft
            .process(&mut self.scratch_in, &mut self.scratch_out);
        Ok(self.scratch_out.clone())
    }

    /// Adds a windowed record; returns its index.
    pub fn add(&mut self, force: &[f64], response: &[f64]) -> Result<usize, SpectralError> {
        let f = self.spectrum(force)?;
        let x = self.spectrum(response)?;
        for k in 0..f.len() {
            self.g_ff[k] += f[k].norm_sqr();
            self.g_xx[k] += x[k].norm_sqr();
            self.g_fx[k] += f[k].conj() * x[k];
        }
        self.last = Some(RecordSpectra {
            force: f,
            response: x,
        });
        self.count += 1;
        Ok(self.count - 1)
    }

    /// Takes the last record added out of the average (after it was rejected); once only.
    pub fn remove_last(&mut self) {
        if let Some(r) = self.last.take() {
            self.count -= 1;
            for k in 0..r.force.len() {
                self.g_ff[k] -= r.force[k].norm_sqr();
                self.g_xx[k] -= r.response[k].norm_sqr();
                self.g_fx[k] -= r.force[k].conj() * r.response[k];
            }
        }
    }

    fn check(&self) -> Result<(), SpectralError> {
        if self.count == 0 {
            Err(SpectralError::Empty)
        } else {
            Ok(())
        }
    }

    /// H1 = G_fx / G_ff per bin.
    pub fn h1(&self) -> Result<Vec<C64>, SpectralError> {
        self.check()?;
        Ok(self
            .g_fx
            .iter()
            .zip(&self.g_ff)
            .map(|(&fx, &ff)| fx / ff)
            .collect())
    }

    /// H2 = G_xx / G_xf per bin.
    pub fn h2(&self) -> Result<Vec<C64>, SpectralError> {
        self.check()?;
        Ok(self
            .g_fx
            .iter()
            .zip(&self.g_xx)
            .map(|(&fx, &xx)| C64::new(xx, 0.0) / fx.conj())
            .collect())
    }

    /// Hv: magnitude sqrt(|H1| |H2|), phase of H1. With |H1| = |G_fx| / G_ff and
    /// |H2| = G_xx / |G_fx|, that is G_fx sqrt(G_xx / (G_ff |G_fx|^2)): no polar form.
    pub fn hv(&self) -> Result<Vec<C64>, SpectralError> {
        self.check()?;
        Ok(self
            .g_fx
            .iter()
            .zip(self.g_ff.iter().zip(&self.g_xx))
            .map(|(&fx, (&ff, &xx))| fx * (xx / (ff * fx.norm_sqr())).sqrt())
            .collect())
    }

    /// The squared magnitude of the last record's own FRF `X / F` at bin `k`, `|X|^2 / |F|^2`
    /// (`None`: no record in the sums, no such bin, or no force there).
    pub fn last_frf_power(&self, k: usize) -> Option<f64> {
        let r = self.last.as_ref()?;
        let (f, x) = (r.force.get(k)?.norm_sqr(), r.response.get(k)?.norm_sqr());
        (f > 0.0).then(|| x / f)
    }

    /// Response auto-power per bin, averaged over the records.
    pub fn response_power(&self) -> Result<Vec<f64>, SpectralError> {
        self.check()?;
        let n = self.count as f64;
        Ok(self.g_xx.iter().map(|g| g / n).collect())
    }

    /// Ordinary coherence per bin (1 by construction with one record).
    pub fn coherence(&self) -> Result<Vec<f64>, SpectralError> {
        self.check()?;
        Ok(coherence(&self.g_ff, &self.g_xx, &self.g_fx))
    }

    /// Coherence of the average without its last record (`None` when fewer than three
    /// records remain meaningful: two are needed for a coherence below 1).
    pub fn coherence_without_last(&self) -> Option<Vec<f64>> {
        let r = self.last.as_ref()?;
        if self.count < 3 {
            return None;
        }
        let ff: Vec<f64> = self
            .g_ff
            .iter()
            .zip(&r.force)
            .map(|(g, f)| g - f.norm_sqr())
            .collect();
        let xx: Vec<f64> = self
            .g_xx
            .iter()
            .zip(&r.response)
            .map(|(g, x)| g - x.norm_sqr())
            .collect();
        let fx: Vec<C64> = self
            .g_fx
            .iter()
            .zip(r.force.iter().zip(&r.response))
            .map(|(g, (f, x))| g - f.conj() * x)
            .collect();
        Some(coherence(&ff, &xx, &fx))
    }
}

fn coherence(ff: &[f64], xx: &[f64], fx: &[C64]) -> Vec<f64> {
    ff.iter()
        .zip(xx)
        .zip(fx)
        .map(|((&a, &b), c)| {
            let d = a * b;
            if d > 0.0 {
                (c.norm_sqr() / d).min(1.0)
            } else {
                0.0
            }
        })
        .collect()
}
