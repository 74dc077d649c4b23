//! The sim-to-real gap (`spinrig diagnose`): where the measurements leave the model (`gap`),
//! what the model predicts of them with an effect added and what it is unsure of
//! (`observe`), the candidate effects (`candidates`), their fit, evidence, identifiability and
//! validation (`fit`), what it reports and its table (`report`), the statistics it decides by
//! (`stats`), the test that would separate confounded candidates (`separate`), and values
//! measured elsewhere taken as sessions (`table`).
//! Pure numerics on results: no I/O, no async.

pub mod candidates;
pub mod fit;
pub mod gap;
pub mod observe;
pub mod report;
pub mod separate;
pub mod stats;
pub mod table;

pub use fit::{Diagnosis, diagnose};
pub use observe::{MeasuredSession, Measurement};
