//! The process heap the `graspd` binary runs on, as it describes itself.
//!
//! With the `jemalloc` feature (the default) the binary's global allocator is jemalloc, built with
//! a background thread and short decay times (`.cargo/config.toml`): pages freed by a large
//! request go back to the OS about a second later, also while the server is idle, where glibc's
//! heap keeps much of a request's peak resident. `_RJEM_MALLOC_CONF` overrides the settings at
//! run time.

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
}
