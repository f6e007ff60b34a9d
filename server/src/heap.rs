//! The process heap the `graspd` binary runs on, as it describes itself.
//!
//! With the `jemalloc` feature (the default) the binary's global allocator is jemalloc, built with
//! a background thread and short decay times (`.cargo/config.toml`): pages freed by a large
//! request go back to the OS about a second later, also while the server is idle, where glibc's
//! heap keeps much of a request's peak resident. It is built unprefixed, so it is the process's
//! `malloc`: libtorch's tensors come from it too, and a forward pass reuses the pages of the one
//! before instead of faulting in fresh ones from glibc each time. `MALLOC_CONF` overrides the
//! settings at run time. [`usage`] reads what the heap holds, for the metrics.

/// The heap and its build-time settings, e.g. `jemalloc (background_thread:true,…)`.
#[must_use]
pub fn describe() -> String {
    #[cfg(feature = "jemalloc")]
    {
        match tikv_jemalloc_ctl::config::malloc_conf::read() {
            Ok(conf) => format!("jemalloc ({})", conf.trim_end_matches('\0').trim()),
            Err(err) => format!("jemalloc (settings unreadable: {err})"),
        }
    }
    #[cfg(not(feature = "jemalloc"))]
    {
        String::from("system malloc")
    }
}

/// Bytes the heap holds at one reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Usage {
    /// In live allocations.
    pub allocated: u64,
    /// In resident pages: live allocations, the heap's own metadata and freed pages not yet
    /// returned to the OS.
    pub resident: u64,
}

/// What the heap holds now (`None` on a heap that does not say: the system malloc).
#[must_use]
pub fn usage() -> Option<Usage> {
    #[cfg(feature = "jemalloc")]
    {
        use tikv_jemalloc_ctl::{epoch, stats};
        // jemalloc's statistics are a snapshot taken at the last epoch advance.
        epoch::advance().ok()?;
        let allocated = stats::allocated::read().ok()?;
        let resident = stats::resident::read().ok()?;
        Some(Usage {
            allocated: u64::try_from(allocated).ok()?,
            resident: u64::try_from(resident).ok()?,
        })
    }
    #[cfg(not(feature = "jemalloc"))]
    {
        None
    }
}

#[cfg(all(test, feature = "jemalloc"))]
mod tests {
    #[test]
    fn jemalloc_is_built_to_return_freed_pages_promptly() {
        let described = super::describe();
        for setting in [
            "background_thread:true",
            "dirty_decay_ms:1000",
            "muzzy_decay_ms:0",
        ] {
            assert!(
                described.contains(setting),
                "{setting} missing: {described}"
            );
        }
    }

    #[test]
    fn usage_counts_a_live_allocation() {
        let before = super::usage().expect("jemalloc reports its usage");
        // Zeroed, so its pages are never touched: counted as allocated, not made resident.
        let block = vec![0_u8; 1 << 30];
        let during = super::usage().expect("jemalloc reports its usage");
        // Other tests allocate and free meanwhile, far less than the margin.
        assert!(
            during.allocated >= before.allocated + (1 << 30) - (128 << 20),
            "{before:?} → {during:?}"
        );
        assert!(during.resident > 0, "{during:?}");
        drop(block);
    }
}
