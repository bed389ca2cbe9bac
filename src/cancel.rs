//! Cooperative cancellation for hosts that embed the library (the Python module turns Ctrl-C
//! into a request). Long loops call [`check`] between event batches, so a request stops a run
//! within one batch (about 10⁵ events); the command-line tool never requests it.
//!
//! The request is process-wide, as a signal is: every run in progress stops. The host clears it
//! with [`clear`] once those runs have returned.

use crate::error::{Error, Result};
use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Ask every run in progress to stop with [`Error::Cancelled`].
pub fn request() {
    REQUESTED.store(true, Ordering::Relaxed);
}

/// Withdraw the request, so that later runs go ahead.
pub fn clear() {
    REQUESTED.store(false, Ordering::Relaxed);
}

pub fn is_requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// `Err(Error::Cancelled)` once a stop was requested.
pub fn check() -> Result<()> {
    if is_requested() {
        Err(Error::Cancelled)
    } else {
        Ok(())
    }
}
