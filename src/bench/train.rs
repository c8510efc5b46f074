//! `panoster bench` entries of the `train` crate.

use super::Entry;

/// This crate's entries.
pub fn entries() -> Vec<Entry> {
    Vec::new()
}
