//! How far long work has come: the library counts units of work as it does them, its caller
//! shows them (the binary draws a bar on a terminal). Nothing here writes anything.

/// Receives the counts of one piece of long work. Every method does nothing by default.
pub trait Progress: Sync {
    /// The work begins: `total` units of `unit` (`None`: not known in advance).
    fn begin(&self, _total: Option<u64>, _unit: &'static str) {}
    /// `done` more units are done.
    fn advance(&self, _done: u64) {}
}

/// No one is watching.
pub struct Unwatched;

impl Progress for Unwatched {}
