//! Sources of sample blocks: the simulator, MCAP replay, and CAN (socket and candump log
//! share one frame decoder).

pub mod can;
pub mod mcap;
pub mod sim;
