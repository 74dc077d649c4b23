//! spinrig: data acquisition and processing for high-speed rotor test rigs, with an embedded
//! rotordynamic finite-element model to hold every measurement against.
//!
//! `config` reads and validates rig configs, `rig` turns one into the embedded model, `fem` is
//! that model (pure numerics), `optim` the least-squares fitter it and later diagnoses use,
//! `predict` gathers the model's predictions for `spinrig predict`, `report` renders them for
//! people. `signal` holds sample blocks and gap accounting, `source` the simulator, MCAP replay
//! and CAN, `record` the MCAP recorder, `recover` the repair of recordings whose writer died,
//! `proto` the recording schema, `rng` the simulator's deterministic random numbers.

pub mod accept;
pub mod analysis;
pub mod blind;
pub mod compare;
pub mod config;
pub mod daemon;
pub mod diagnose;
pub mod dsp;
pub mod effects;
pub mod export;
pub mod fault;
pub mod fem;
pub mod live;
pub mod measured;
pub mod optim;
pub mod pipeline;
pub mod plots;
pub mod predict;
pub mod proto;
pub mod record;
pub mod recover;
pub mod render;
pub mod replay;
pub mod report;
pub mod rig;
pub mod rng;
pub mod session;
pub mod signal;
pub mod simulate;
pub mod source;
