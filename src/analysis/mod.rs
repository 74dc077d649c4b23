//! A session's analysis, the same live and offline: the processors of a test kind set up from
//! the rig config, fed block by block, their results held against the embedded model. `hammer`
//! for hammer tests, `runup` for spin-up tests.

pub mod hammer;
pub mod runup;

pub use hammer::{FrfReport, HammerAnalysis, HammerResults};
pub use runup::{RunupAnalysis, RunupResults};

/// One results message, ready to record.
#[derive(Clone, Debug, PartialEq)]
pub enum ResultMessage {
    Hit(crate::proto::HitVerdict),
    Frf(crate::proto::Frf),
    Modes(crate::proto::Modes),
    Comparison(crate::proto::Comparison),
    Speed(crate::proto::Speed),
    Order(crate::proto::OrderPoint),
    Waterfall(crate::proto::WaterfallRow),
    Critical(crate::proto::CriticalSpeedCheck),
    Balance(crate::proto::BalanceEstimate),
    Alarm(crate::proto::Alarm),
}
