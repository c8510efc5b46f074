//! A scratch folder: a fresh, empty folder under the system's temporary folder for a test or a benchmark's
//! generated files, removed when dropped (kept when dropped by a panic, so a failed test leaves it to look at).

use crate::files::FileError;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Scratch folders made by this process, so two with the same name never meet.
static MADE: AtomicUsize = AtomicUsize::new(0);

/// A fresh folder `panoster-<name>-<pid>-<n>` in the temporary folder, removed on drop.
#[derive(Debug)]
pub struct TempDir(PathBuf);

impl TempDir {
    /// Makes the folder (empty).
    pub fn new(name: &str) -> Result<TempDir, FileError> {
        let n = MADE.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("panoster-{name}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| FileError::new(&dir, format!("cannot create: {e}")))?;
        Ok(TempDir(dir))
    }
}

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TempDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for TempDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folders_are_fresh_distinct_and_removed() {
        let (a, b) = (TempDir::new("scratch").unwrap(), TempDir::new("scratch").unwrap());
        assert_ne!(&*a, &*b);
        std::fs::write(a.join("x"), b"x").unwrap();
        let kept = a.to_path_buf();
        drop(a);
        assert!(!kept.exists());
        assert!(b.is_dir() && std::fs::read_dir(&*b).unwrap().next().is_none());
    }
}
