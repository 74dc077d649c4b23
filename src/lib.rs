//! spinrig: data acquisition and processing for high-speed rotor test rigs, with an embedded
//! rotordynamic finite-element model to hold every measurement against.
//!
//! `config` reads and validates rig configs, `rig` turns one into the embedded model, `fem` is
//! that model (pure numerics), `optim` the least-squares fitter it and later diagnoses use,
//! `predict` gathers the model's predictions for `spinrig predict`, `report` renders them for
//! people.

pub mod config;
pub mod fem;
pub mod optim;
pub mod predict;
pub mod report;
pub mod rig;
