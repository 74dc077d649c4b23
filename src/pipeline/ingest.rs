//! The ingest bookkeeping of a file's blocks done where they are read: each block checked
//! against its channel (`checks`) and tallied (`signal::ChannelTally`) before it is handed on,
//! so that a replay's reading thread carries this work and its analysis thread only analyses.

use super::checks::{BlockChecks, BlockError, Checkup};
use super::events::{Samples, SourceEvent};
use crate::proto::{IngestEvent, SampleBlock};
use crate::signal::Tallies;

/// An event of the source, with a block's checks done.
#[derive(Debug)]
pub enum Checked {
    /// Any event but a block.
    Event(SourceEvent),
    /// A block, what to do with it, and the ingest events its checks found.
    Block {
        block: SampleBlock,
        checkup: Checkup,
        found: Vec<IngestEvent>,
    },
    /// A block that contradicts its channel (bad input): nothing after it is checked.
    Contradiction(BlockError),
}

/// `events` with every block checked and the blocks' used samples tallied per channel.
pub struct CheckedEvents<S> {
    events: S,
    checks: BlockChecks,
    tallies: Tallies,
    stopped: bool,
}

impl<S> CheckedEvents<S> {
    pub fn new(events: S) -> Self {
        Self {
            events,
            checks: BlockChecks::default(),
            tallies: Tallies::new(),
            stopped: false,
        }
    }

    /// The source, and the tallies of the blocks handed on.
    pub fn into_parts(self) -> (S, Tallies) {
        (self.events, self.tallies)
    }
}

impl<S: Iterator<Item = SourceEvent>> Iterator for CheckedEvents<S> {
    type Item = Checked;

    fn next(&mut self) -> Option<Checked> {
        if self.stopped {
            return None;
        }
        match self.events.next()? {
            SourceEvent::Block(block) => {
                let mut found = Vec::new();
                match self.checks.check(&block, &mut found) {
                    Ok(checkup) => {
                        if let Some(used) = checkup.apply(&block) {
                            // the channel's name cloned only for its first block
                            match self.tallies.get_mut(&used.channel) {
                                Some(t) => t.add(&used),
                                None => self
                                    .tallies
                                    .entry(used.channel.clone())
                                    .or_default()
                                    .add(&used),
                            }
                        }
                        Some(Checked::Block {
                            block,
                            checkup,
                            found,
                        })
                    }
                    Err(e) => {
                        self.stopped = true;
                        Some(Checked::Contradiction(e))
                    }
                }
            }
            other => Some(Checked::Event(other)),
        }
    }
}

impl Samples for Checked {
    fn samples(&self) -> usize {
        match self {
            Checked::Block { block, .. } => block.samples.len(),
            _ => 0,
        }
    }
}
