//! The embedded rotordynamic finite-element model: pure numerics, no I/O, no async.
//!
//! `element` gives the Timoshenko beam matrices, `rotor` meshes a geometry and assembles the free
//! rotor, `modes` gives its free-free modes and FRFs, `support` and `supported` join it to ground
//! through viscoelastic mounts, `system` is the linear system both full and reduced models share,
//! `campbell` sweeps speed for whirl branches and critical speeds (`track` follows one pole
//! to a new speed), `response` computes unbalance
//! responses and receptances, `burst` the centrifugal strength of the active part, `oring` the
//! O-ring identification, `eigen` the dense eigen-solvers, `banded` the lowest modes of a
//! banded pencil (what the reduction basis and the hammer analysis ask for) and `products` the
//! products with matrices that are mostly zero. Inputs are SI; the
//! rig config is translated into them elsewhere.

pub mod banded;
pub mod burst;
pub mod campbell;
pub mod eigen;
pub mod element;
pub mod modes;
pub mod oring;
pub mod products;
pub mod response;
pub mod rotor;
pub mod support;
pub mod supported;
pub mod system;
pub mod track;

/// What can go wrong inside the model.
#[derive(Debug, thiserror::Error)]
pub enum FemError {
    /// The geometry cannot be meshed or assembled.
    #[error("rotor geometry: {0}")]
    Geometry(String),
    /// A numerical step failed (a singular matrix, an eigen-solver that did not converge).
    #[error("numerical failure: {0}")]
    Numerical(String),
}
