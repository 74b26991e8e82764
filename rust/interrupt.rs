//! Interrupting long engine calls. A call that may run long (training, maximisation, and
//! the plans and observations made of them) takes an [`Interrupt`] and checks it between
//! steps — an Adam step of one member, an iteration of one maximiser start — returning
//! [`Error::Interrupted`] once it is raised. The Python bindings raise it when a signal
//! (Ctrl-C) is pending; the callers that mutate the learner undo what the interrupted call
//! did, so an interrupted call leaves the learner as it was before it.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::error::{Error, Result};

/// A flag a long call polls; [`Interrupt::NEVER`] is never raised.
#[derive(Clone, Copy, Debug, Default)]
pub struct Interrupt<'a>(Option<&'a AtomicBool>);

impl<'a> Interrupt<'a> {
    /// An interrupt that never comes (the engine's plain entry points use it).
    pub const NEVER: Interrupt<'static> = Interrupt(None);

    /// An interrupt raised by storing `true` into `flag`.
    pub fn new(flag: &'a AtomicBool) -> Self {
        Self(Some(flag))
    }

    /// Whether the interrupt has been raised.
    pub fn raised(&self) -> bool {
        self.0.is_some_and(|f| f.load(Ordering::Relaxed))
    }

    /// `Err(Error::Interrupted)` once raised.
    pub fn check(&self) -> Result<()> {
        if self.raised() {
            Err(Error::Interrupted)
        } else {
            Ok(())
        }
    }
}
