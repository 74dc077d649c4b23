//! The sim-to-real gap (`spinrig diagnose`, being built): where the measurements leave the
//! model (`gap`); the candidate effects that would explain it and their fit come next. Pure
//! numerics on results: no I/O, no async.

pub mod gap;
