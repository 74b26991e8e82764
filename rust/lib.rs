pub mod bandit;
pub mod ensemble;
pub mod error;
pub mod maximize;
