//! spinrig: data acquisition and processing for high-speed rotor test rigs, with an embedded
//! rotordynamic finite-element model to hold every measurement against.
//!
//! - The rig and its model: `config` reads and validates rig configs, `rig` turns one into
//!   the embedded model (built once per config and shared: `pipeline::ChosenConfig::model`,
//!   `rig::Models`), `fem` is that model (pure numerics), `optim` the least-squares
//!   fitter it and the diagnosis use, `effects` the unmodelled effects as changes to a config,
//!   `predict` gathers the model's predictions for `spinrig predict`.
//! - The session pipeline: `session` is the session contract, `pipeline` the one path from
//!   source events to results (its sources, the config rule, the dispatch by test kind);
//!   `source` holds the simulator (`sim`), the MCAP reader and the CAN decoder and socket,
//!   `signal` sample blocks and gap accounting, `proto` the recording schema, `rng` the
//!   simulator's deterministic random numbers.
//! - Processing, pure numerics: `dsp` (spectra, hits, modal fit, tacho, orders, waterfall,
//!   critical speeds), `analysis` (a session's processors set up from its config and model,
//!   and its results held against the model), `compare` (measured against predicted modes),
//!   `diagnose` (the sim-to-real gap), `blind` (the diagnosis on simulated sessions whose
//!   effect it is not told), `measured` (values measured elsewhere).
//! - Drivers and sinks: `daemon` (`spinrig run`), `replay` (a file through the pipeline),
//!   `simulate`, `record` (the MCAP recorder), `recover` (recordings whose writer died),
//!   `live` (the Foxglove live view), `accept` (acceptance checks), `export` (UFF 58, CSV),
//!   `plots`, `render` and `report` (the text people read), `fault` (which failures are the
//!   machine's, for the exit code), `output` (outputs staged beside their destination and
//!   renamed into place, so that no command destroys good data). The `spinrig` binary (`src/bin/spinrig`) parses, calls
//!   these, renders and exits; every error it gets is a typed one of theirs.

pub mod accept;
pub mod analysis;
pub mod balance;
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
pub mod output;
pub mod pipeline;
pub mod plots;
pub mod predict;
pub mod progress;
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
