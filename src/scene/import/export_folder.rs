//! The temporary folder a USD export writes into, and its removal on every
//! way a load can end: normally (the folder is dropped), by SIGINT, SIGTERM or
//! SIGHUP (a handler kills the exporter, removes the folder and lets the
//! signal end the process), or by SIGKILL, which no handler sees: then the
//! next load removes every export folder whose process is gone (the folder is
//! named after its process). The exporter is killed when its parent dies
//! (`PR_SET_PDEATHSIG`), so it never writes into a folder after it was
//! removed.

use std::ffi::{c_char, c_int, CString};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI32, AtomicPtr, Ordering};

const PREFIX: &str = "fresco-export-";

/// The files the exporter writes (`tools/usd_export.py`: temporary names,
/// then renamed).
const FILES: [&str; 4] = ["scene.json", "scene.bin", "scene.json.tmp", "scene.bin.tmp"];

const SIGHUP: c_int = 1;
const SIGINT: c_int = 2;
const SIGKILL: c_int = 9;
const SIGTERM: c_int = 15;
const SIG_DFL: usize = 0;
const PR_SET_PDEATHSIG: c_int = 1;
const HANDLED: [c_int; 3] = [SIGHUP, SIGINT, SIGTERM];

extern "C" {
    fn signal(signum: c_int, handler: usize) -> usize;
    fn kill(pid: c_int, sig: c_int) -> c_int;
    fn waitpid(pid: c_int, status: *mut c_int, options: c_int) -> c_int;
    fn unlink(path: *const c_char) -> c_int;
    fn rmdir(path: *const c_char) -> c_int;
    fn raise(sig: c_int) -> c_int;
    fn prctl(option: c_int, ...) -> c_int;
    fn getppid() -> c_int;
}

/// The running exporter's process id (0: none).
static EXPORTER: AtomicI32 = AtomicI32::new(0);
/// The paths the signal handler removes: the files, then the folder last.
/// Leaked on purpose: a handler may read them at any time.
static TO_REMOVE: AtomicPtr<Vec<CString>> = AtomicPtr::new(std::ptr::null_mut());

/// Only async-signal-safe calls (kill, waitpid, unlink, rmdir, signal, raise).
extern "C" fn on_signal(sig: c_int) {
    let exporter = EXPORTER.load(Ordering::SeqCst);
    // SAFETY: plain system calls on values prepared before the handler was
    // installed; the path list is never freed.
    unsafe {
        if exporter > 0 {
            kill(exporter, SIGKILL);
            waitpid(exporter, std::ptr::null_mut(), 0);
        }
        let paths = TO_REMOVE.load(Ordering::SeqCst);
        if !paths.is_null() {
            let paths = &*paths;
            for (i, p) in paths.iter().enumerate() {
                if i + 1 < paths.len() {
                    unlink(p.as_ptr());
                } else {
                    rmdir(p.as_ptr());
                }
            }
        }
        signal(sig, SIG_DFL);
        raise(sig);
    }
}

/// An export folder, removed (with the handlers restored) when dropped.
pub struct ExportFolder {
    dir: PathBuf,
    previous: Vec<(c_int, usize)>,
}

impl ExportFolder {
    /// Removes stale export folders, then creates this process's one. The
    /// handler knows the folder's paths before the folder exists, so no
    /// signal finds a folder it would not remove.
    pub fn create() -> std::io::Result<ExportFolder> {
        static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let temp = std::env::temp_dir();
        remove_stale(&temp);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let count = COUNTER.fetch_add(1, Ordering::SeqCst);
        let dir = temp.join(format!("{PREFIX}{}-{count}x{nanos}", std::process::id()));
        let mut paths: Vec<CString> = FILES
            .iter()
            .map(|f| dir.join(f))
            .chain([dir.clone()])
            .filter_map(|p| CString::new(p.into_os_string().into_encoded_bytes()).ok())
            .collect();
        paths.shrink_to_fit();
        TO_REMOVE.store(Box::into_raw(Box::new(paths)), Ordering::SeqCst);
        // SAFETY: installs a handler that only makes async-signal-safe calls.
        let previous = HANDLED
            .iter()
            .map(|&sig| (sig, unsafe { signal(sig, on_signal as *const () as usize) }))
            .collect();
        let folder = ExportFolder { dir, previous };
        std::fs::create_dir(&folder.dir)?;
        Ok(folder)
    }

    pub fn path(&self) -> &Path {
        &self.dir
    }
}

impl Drop for ExportFolder {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
        for &(sig, handler) in &self.previous {
            // SAFETY: restores the handler that was there before.
            unsafe { signal(sig, handler) };
        }
        TO_REMOVE.store(std::ptr::null_mut(), Ordering::SeqCst);
    }
}

/// Records the exporter's process while it runs, for the signal handler.
pub fn exporter_running(pid: Option<u32>) {
    let pid = pid.and_then(|p| i32::try_from(p).ok()).unwrap_or(0);
    EXPORTER.store(pid, Ordering::SeqCst);
}

/// Makes a spawned exporter die with this process. A parent that died
/// while the child was being set up never sends the signal, so the child
/// checks that its parent is still the one that spawned it.
pub fn dies_with_parent(cmd: &mut std::process::Command) {
    use std::os::unix::process::CommandExt;
    const ESRCH: i32 = 3;
    let parent = std::process::id() as c_int;
    // SAFETY: prctl and getppid are async-signal-safe, and the error is made
    // without allocating, as pre_exec requires.
    unsafe {
        cmd.pre_exec(move || {
            prctl(PR_SET_PDEATHSIG, SIGKILL as std::ffi::c_ulong);
            if getppid() != parent {
                return Err(std::io::Error::from_raw_os_error(ESRCH));
            }
            Ok(())
        });
    }
}

/// Removes export folders in `temp` whose process no longer runs.
fn remove_stale(temp: &Path) {
    // only where process ids can be looked up
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(temp) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(folder_owner) else {
            continue;
        };
        if !PathBuf::from("/proc").join(pid.to_string()).exists() {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

/// The process id in an export folder's name `fresco-export-PID-N`.
fn folder_owner(name: &str) -> Option<u32> {
    let (pid, _) = name.strip_prefix(PREFIX)?.split_once('-')?;
    pid.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folder_names() {
        assert_eq!(folder_owner("fresco-export-4242-3x12345"), Some(4242));
        assert_eq!(folder_owner("fresco-export-a1B2c3"), None);
        assert_eq!(folder_owner("other-4242-x"), None);
    }
}
