//! Signal processing, pure numerics (no I/O, no async): windows and cross-spectral FRF
//! estimators today; impact-hit processing, modal fitting, tacho and orders to come.

pub mod hammer;
pub mod impact;
pub mod modal;
pub mod spectral;
pub mod speed;
pub mod tacho;
pub mod vibration_speed;
pub mod window;
