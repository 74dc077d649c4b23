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

pub use fit::{Diagnosis, diagnose, diagnose_watched};
pub use observe::{MeasuredSession, Measurement};

/// Why a diagnosis cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum DiagnoseError {
    #[error(transparent)]
    Analysis(#[from] crate::analysis::AnalysisError),
    #[error(transparent)]
    Model(#[from] crate::fem::FemError),
    #[error(transparent)]
    Effect(#[from] crate::effects::EffectError),
    /// A session the diagnosis cannot read (no mode identified, no 1X cut, not analysed).
    #[error("{0}")]
    Unfit(String),
    /// The diagnosis' own bookkeeping broke (a bug, not the input's fault).
    #[error("{0}")]
    Internal(&'static str),
    /// An error of one session, named by its label.
    #[error("{label}: {source}")]
    Session {
        label: String,
        source: Box<DiagnoseError>,
    },
}

impl DiagnoseError {
    /// This error, as one of the session `label`'s.
    pub fn of(self, label: &str) -> Self {
        DiagnoseError::Session {
            label: label.to_string(),
            source: Box::new(self),
        }
    }
}
