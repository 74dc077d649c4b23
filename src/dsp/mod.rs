//! Signal processing, pure numerics (no I/O, no async): windows and cross-spectral FRF
//! estimators, impact hits, modal fitting, speed, waterfall, orders and critical speeds.

pub mod critical;
pub mod decimate;
pub mod hammer;
pub mod impact;
pub mod modal;
pub mod orders;
pub mod spectral;
pub mod speed;
pub mod tacho;
pub mod vibration_speed;
pub mod waterfall;
pub mod window;

/// The median of `xs` (the mean of the middle two for an even count), sorting `xs` in place;
/// `None` when it is empty. The one median of the crate.
pub fn median(xs: &mut [f64]) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    Some(match n % 2 {
        1 => xs[n / 2],
        _ => 0.5 * (xs[n / 2 - 1] + xs[n / 2]),
    })
}
