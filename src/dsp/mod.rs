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
