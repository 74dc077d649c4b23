//! A session's analysis, the same live and offline: the processors of a test kind set up from
//! the rig config, fed block by block, their results held against the embedded model. `hammer`
//! for hammer tests, `runup` for spin-up tests.

pub mod hammer;
pub mod runup;

pub use hammer::{FrfReport, HammerAnalysis, HammerModel, HammerResults};
pub use runup::{RunupAnalysis, RunupResults};

/// Why a session's analysis, or its model, cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// The rig config lacks what the analysis needs; the message names the field.
    #[error("{0}")]
    Config(String),
    #[error("no model node at {0} mm")]
    NoNode(f64),
    #[error(transparent)]
    Model(#[from] crate::fem::FemError),
}

/// One results message, ready to record.
#[derive(Clone, Debug, PartialEq)]
pub enum ResultMessage {
    Hit(crate::proto::HitVerdict),
    Frf(Box<crate::proto::Frf>),
    Modes(crate::proto::Modes),
    Comparison(crate::proto::Comparison),
    Speed(crate::proto::Speed),
    Order(crate::proto::OrderPoint),
    Waterfall(crate::proto::WaterfallRow),
    Critical(crate::proto::CriticalSpeedCheck),
    Balance(crate::proto::BalanceEstimate),
    Alarm(crate::proto::Alarm),
}

macro_rules! each_message {
    ($self:expr, $m:ident => $body:expr) => {
        match $self {
            $crate::analysis::ResultMessage::Hit($m) => $body,
            $crate::analysis::ResultMessage::Frf(boxed) => {
                let $m = boxed.as_ref();
                $body
            }
            $crate::analysis::ResultMessage::Modes($m) => $body,
            $crate::analysis::ResultMessage::Comparison($m) => $body,
            $crate::analysis::ResultMessage::Speed($m) => $body,
            $crate::analysis::ResultMessage::Order($m) => $body,
            $crate::analysis::ResultMessage::Waterfall($m) => $body,
            $crate::analysis::ResultMessage::Critical($m) => $body,
            $crate::analysis::ResultMessage::Balance($m) => $body,
            $crate::analysis::ResultMessage::Alarm($m) => $body,
        }
    };
}

pub(crate) use each_message;

impl ResultMessage {
    /// The protobuf message name (the MCAP and Foxglove schema name).
    pub fn schema_name(&self) -> String {
        fn name<M: prost::Name>(_: &M) -> String {
            M::full_name()
        }
        each_message!(self, m => name(m))
    }

    /// The message's protobuf encoding, appended to `buf`.
    pub fn encode_into(&self, buf: &mut Vec<u8>) {
        each_message!(self, m => prost::Message::encode_raw(m, buf))
    }
}
