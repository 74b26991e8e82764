//! The Python face of the engine, one file per class. Bindings only — every numeric and
//! every decision lives in the engine's modules; these convert arguments, release the GIL
//! around the work, and turn engine errors into precise Python exceptions. They keep no
//! state of their own beside the engine's.

pub mod bandit;
pub mod controller;
pub mod convert;
pub mod ensemble;
pub mod obs;
