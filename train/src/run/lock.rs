//! One run per folder: `run.lock` in the run folder names the process that trains there (pid, host,
//! start time). It is made with `create_new`, so of two runs started together exactly one gets it; it is
//! removed when the run ends, on success, on an error and after Ctrl-C. A lock whose process is no longer
//! alive (a run killed by SIGKILL or a second Ctrl-C) is stale: the next run says so and takes it over.

use crate::error::{Result, TrainError};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// File of the lock in the run folder.
pub(crate) const LOCK_FILE: &str = "run.lock";

/// Who holds a run folder.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct Holder {
    /// Process id.
    pub(crate) pid: u32,
    /// Host name (a pid means something only on its host).
    pub(crate) host: String,
    /// Start time, seconds since 1970 (UTC).
    pub(crate) started: u64,
}

impl Holder {
    /// This process, now.
    fn this_process() -> Holder {
        let started = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
        Holder { pid: std::process::id(), host: host_name(), started }
    }

    fn describe(&self) -> String {
        format!("pid {} on host {}, started {}", self.pid, self.host, super::folder::utc_time(self.started))
    }
}

/// The host name, or `?` where it cannot be read.
fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most `buf.len()` bytes into the buffer we own.
    if unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } != 0 {
        return "?".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

/// Whether process `pid` of this host is alive (it exists, ours or another user's).
fn alive(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else { return false };
    // SAFETY: signal 0 sends nothing; it only asks whether the process exists.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// The held lock of a run folder; dropping it releases the folder.
#[derive(Debug)]
pub(crate) struct RunLock {
    path: PathBuf,
    holder: Holder,
}

impl RunLock {
    /// Takes the lock of the run folder `dir` (which exists), refusing when a live process holds it;
    /// `say` is told when a stale lock is taken over.
    pub(crate) fn acquire(dir: &Path, say: impl Fn(String)) -> Result<RunLock> {
        let path = dir.join(LOCK_FILE);
        let holder = Holder::this_process();
        let text = serde_json::to_string(&holder).map_err(|e| TrainError::json(LOCK_FILE, e))?;
        // Two tries: the second after a stale lock was removed.
        for _ in 0..2 {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    f.write_all(text.as_bytes()).map_err(|e| TrainError::io(&path, "cannot write", e))?;
                    return Ok(RunLock { path, holder });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(TrainError::io(&path, "cannot create", e)),
            }
            let other = match std::fs::read_to_string(&path) {
                Ok(t) => serde_json::from_str::<Holder>(&t).ok(),
                // Released between our two calls: try again.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => return Err(TrainError::io(&path, "cannot read", e)),
            };
            let Some(other) = other else {
                return Err(TrainError::file(
                    &path,
                    "is not a lock file panoster wrote: remove it if no run trains in this folder",
                ));
            };
            if other.host != holder.host {
                return Err(TrainError::file(
                    dir,
                    format!(
                        "in use by another run ({}; lock file {}): remove the lock file if that run has ended",
                        other.describe(),
                        path.display()
                    ),
                ));
            }
            if alive(other.pid) {
                return Err(TrainError::file(
                    dir,
                    format!(
                        "in use by another run ({}; lock file {}): wait for it to end, or choose another --out",
                        other.describe(),
                        path.display()
                    ),
                ));
            }
            say(format!("taking over the stale lock {} ({}, no longer running)", path.display(), other.describe()));
            match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(TrainError::io(&path, "cannot remove the stale lock", e)),
            }
        }
        Err(TrainError::file(dir, "in use: another run took the lock file at the same moment"))
    }

    /// Who holds it (this process).
    #[cfg(test)]
    pub(crate) fn holder(&self) -> &Holder {
        &self.holder
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Only our own lock goes (a lock removed by hand and taken by another run stays).
        let ours = std::fs::read_to_string(&self.path)
            .ok()
            .and_then(|t| serde_json::from_str::<Holder>(&t).ok())
            .is_some_and(|h| h == self.holder);
        if ours {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;

    #[test]
    fn a_held_lock_refuses_a_second_run_naming_the_folder_and_the_pid() {
        let dir = kitti::TempDir::new("lock-held").unwrap();
        let lock = RunLock::acquire(&dir, |_| {}).unwrap();
        assert!(dir.join(LOCK_FILE).exists());
        let e = RunLock::acquire(&dir, |_| {}).unwrap_err().to_string();
        assert!(e.contains(&dir.display().to_string()), "{e}");
        assert!(e.contains(&format!("pid {}", std::process::id())) && e.contains("in use"), "{e}");
        drop(lock);
        assert!(!dir.join(LOCK_FILE).exists(), "released on drop");
        RunLock::acquire(&dir, |_| {}).unwrap();
    }

    #[test]
    fn a_stale_lock_is_taken_over_with_a_message() {
        let dir = kitti::TempDir::new("lock-stale").unwrap();
        // A process that has ended: its pid is not alive (nor reused this quickly).
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let stale = Holder { pid: dead, host: host_name(), started: 0 };
        std::fs::write(dir.join(LOCK_FILE), serde_json::to_string(&stale).unwrap()).unwrap();
        let said = RefCell::new(Vec::new());
        let lock = RunLock::acquire(&dir, |m| said.borrow_mut().push(m)).unwrap();
        assert_eq!(lock.holder().pid, std::process::id());
        let said = said.into_inner();
        assert!(said.len() == 1 && said[0].contains("stale") && said[0].contains(&format!("pid {dead}")), "{said:?}");
        let on_disk: Holder = serde_json::from_str(&std::fs::read_to_string(dir.join(LOCK_FILE)).unwrap()).unwrap();
        assert_eq!(&on_disk, lock.holder());
    }

    #[test]
    fn a_lock_of_another_host_or_unreadable_is_refused() {
        let dir = kitti::TempDir::new("lock-other").unwrap();
        let other = Holder { pid: 1, host: format!("{}-elsewhere", host_name()), started: 0 };
        std::fs::write(dir.join(LOCK_FILE), serde_json::to_string(&other).unwrap()).unwrap();
        let e = RunLock::acquire(&dir, |_| {}).unwrap_err().to_string();
        assert!(e.contains("-elsewhere") && e.contains("remove the lock file"), "{e}");
        std::fs::write(dir.join(LOCK_FILE), "garbage").unwrap();
        let e = RunLock::acquire(&dir, |_| {}).unwrap_err().to_string();
        assert!(e.contains(LOCK_FILE) && e.contains("not a lock file"), "{e}");
    }
}
