//! Cancellation of one call's work: a flag the caller sets when nobody waits for the answer any
//! more (the client went away, the deadline passed), which long stages read between steps and
//! stop on.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A cancellation token; [`Cancel::default`] is never cancelled.
///
/// ```
/// use graspd_geometry::Cancel;
/// let (cancel, flag) = Cancel::new();
/// assert!(!cancel.is_cancelled());
/// flag.store(true, std::sync::atomic::Ordering::Relaxed);
/// assert!(cancel.clone().is_cancelled());
/// assert!(!Cancel::default().is_cancelled());
/// ```
#[derive(Debug, Clone, Default)]
pub struct Cancel(Option<Arc<AtomicBool>>);

impl Cancel {
    /// A token and the flag that cancels it.
    #[must_use]
    pub fn new() -> (Self, Arc<AtomicBool>) {
        let flag = Arc::new(AtomicBool::new(false));
        (Self(Some(Arc::clone(&flag))), flag)
    }

    /// Whether the work should stop.
    #[must_use]
    #[inline]
    pub fn is_cancelled(&self) -> bool {
        self.0
            .as_ref()
            .is_some_and(|flag| flag.load(Ordering::Relaxed))
    }
}

/// Tokens compare equal: a token says whether to stop, not what is computed, so settings that
/// carry one compare by their values alone.
impl PartialEq for Cancel {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}
