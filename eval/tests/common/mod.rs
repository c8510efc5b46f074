//! Helpers shared by the eval integration tests.

use std::path::PathBuf;

/// A fresh folder under the system temp dir (named after the test and the process), removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    /// Creates `panoster-eval-{name}-{pid}`, emptied first.
    pub fn new(name: &str) -> Self {
        let p = std::env::temp_dir().join(format!("panoster-eval-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
