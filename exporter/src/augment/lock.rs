//! The lock of an output folder: one `interaug augment` (or `augment
//! merge`) writes a folder at a time, also across the machines of a
//! cluster that share the file system.
//!
//! The lock is the file `DIR/.interaug-lock`, a small JSON record of its
//! holder (command, pid, host, start time, the host's boot id and the
//! process's start tick). It is written whole to a temporary and
//! hard-linked into place, which fails when a lock is there (atomic on
//! local file systems and on NFS alike; where hard links are not
//! supported, `create_new`). While the run lasts, a thread touches the
//! file every [`HEARTBEAT`] (its modification time is the heartbeat) and
//! checks that the lock is still the run's own; at the end, after an
//! error too, the lock is removed (and the folder, if the run created it
//! and left it empty).
//!
//! A lock that is there already is, in this order:
//!
//! - **held**, refused with the holder's pid, host and start time, unless
//!   it is stale:
//! - **stale** when its holder is gone: on the same host (same host name,
//!   boot id and pid namespace), the process with its pid and start tick is
//!   not running (a crashed or killed run; checked through `/proc`); or,
//!   for a holder elsewhere (another host, boot or pid namespace, or where
//!   `/proc` is missing), its heartbeat is older than [`STALE_AFTER`] (the
//!   machine crashed or restarted, the task was killed). A stale lock is
//!   taken over, with a note on stderr.
//! - `--break-lock` removes any lock, held or not: for a holder that is
//!   known to be gone before its heartbeat ages.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The lock file's name in the folder.
pub const LOCK: &str = ".interaug-lock";
/// How often the holder touches its lock.
pub const HEARTBEAT: Duration = Duration::from_secs(30);
/// A lock whose heartbeat is older than this is stale (holders on other
/// machines, whose process cannot be looked up).
pub const STALE_AFTER: Duration = Duration::from_secs(10 * 60);

/// Who holds a lock: the lock file's contents.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Holder {
    /// `augment` or `augment merge`.
    pub command: String,
    /// Its process id.
    pub pid: u32,
    /// Its host name.
    pub host: String,
    /// When it started, UTC (`2026-12-22T08:12:03Z`).
    pub started: String,
    /// The host's boot id (Linux): a process of another boot (or of
    /// another machine of the same name) cannot be looked up.
    pub boot_id: Option<String>,
    /// The process's start time in clock ticks since boot (Linux), to tell
    /// a pid used again by another process.
    pub pid_start: Option<u64>,
    /// Its pid namespace (Linux, `pid:[…]`): containers on one host that
    /// share a host name and boot id see other pids.
    #[serde(default)]
    pub pid_ns: Option<String>,
    /// Unique per lock taken, so a run recognises its own lock.
    pub token: String,
}

impl std::fmt::Display for Holder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "interaug {} (pid {} on host {}, started {})",
            self.command, self.pid, self.host, self.started
        )
    }
}

fn read_trimmed(path: &str) -> Option<String> {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim().to_owned())
        .filter(|s| !s.is_empty())
}

/// This machine's host name.
pub fn host_name() -> String {
    read_trimmed("/proc/sys/kernel/hostname")
        .or_else(|| read_trimmed("/etc/hostname"))
        .or_else(|| std::env::var("HOSTNAME").ok().filter(|s| !s.is_empty()))
        .unwrap_or_else(|| "unknown".to_owned())
}

fn boot_id() -> Option<String> {
    read_trimmed("/proc/sys/kernel/random/boot_id")
}

fn pid_ns() -> Option<String> {
    std::fs::read_link("/proc/self/ns/pid")
        .ok()
        .map(|p| p.to_string_lossy().into_owned())
}

/// Field 22 of `/proc/<pid>/stat`, the process's start time in clock
/// ticks after boot; `None` where there is no such process (or no
/// `/proc`).
fn pid_start(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces.
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(19)?.parse().ok()
}

/// `2026-12-22T08:12:03Z` of seconds after the Unix epoch.
pub fn utc(secs: u64) -> String {
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Howard Hinnant's days-to-civil.
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

fn now_secs() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

static LOCKS: AtomicUsize = AtomicUsize::new(0);

fn lock_error(dir: &Path, reason: String) -> Error {
    Error::Augment {
        dir: dir.to_owned(),
        reason,
    }
}

/// What a lock found in place is.
enum Found {
    /// Its holder runs (or may run): refused.
    Held(String),
    /// Its holder is gone, for this reason.
    Stale(String),
}

/// Judges the lock `text` at `path` ([module docs](self)).
fn judge(path: &Path, text: &[u8]) -> Found {
    let age = std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| SystemTime::now().duration_since(t).ok())
        .unwrap_or_default();
    let beat = |what: &str| {
        if age > STALE_AFTER {
            Found::Stale(format!(
                "{what}; its heartbeat stopped {} min ago (stale after {} min)",
                age.as_secs() / 60,
                STALE_AFTER.as_secs() / 60
            ))
        } else {
            Found::Held(format!("{what}, its heartbeat {} s ago", age.as_secs()))
        }
    };
    let Ok(h) = serde_json::from_slice::<Holder>(text) else {
        return beat("held by an unreadable lock");
    };
    let same_host = h.host == host_name();
    let here = boot_id();
    let ns = pid_ns();
    // Its process can be looked up only from the same host, boot and pid
    // namespace (another boot id may be another machine of the same name).
    if same_host && here.is_some() && h.boot_id == here && ns.is_some() && h.pid_ns == ns {
        return match pid_start(h.pid) {
            Some(start) if h.pid_start.is_none_or(|s| s == start) => {
                Found::Held(format!("held by {h}, which is running"))
            }
            _ => Found::Stale(format!(
                "held by {h}, which is no longer running on this host"
            )),
        };
    }
    beat(&format!("held by {h}"))
}

/// The lock of one folder while a run writes it; dropped, it removes the
/// lock file (when it is still this run's) and the folders it created
/// (when empty).
#[derive(Debug)]
pub struct Lock {
    path: PathBuf,
    text: Vec<u8>,
    created: Vec<PathBuf>,
    lost: Arc<AtomicBool>,
    stop: Option<mpsc::Sender<()>>,
    beat: Option<std::thread::JoinHandle<()>>,
}

impl Lock {
    /// Takes the lock of `dir` (created, with its parents, if missing) for
    /// `command`; a stale lock is taken over (a note on stderr), and with
    /// `break_lock` any lock. Refused while another run holds it, naming
    /// the holder.
    pub fn acquire(dir: &Path, command: &str, break_lock: bool) -> Result<Self> {
        let mut created = Vec::new();
        crate::safe_write::create_dir_recorded(dir, &mut created).map_err(|e| {
            crate::safe_write::write_error(dir, format!("cannot create the folder: {e}"))
        })?;
        let path = dir.join(LOCK);
        let n = LOCKS.fetch_add(1, Ordering::Relaxed);
        let secs = now_secs();
        let pid = std::process::id();
        let holder = Holder {
            command: command.to_owned(),
            pid,
            host: host_name(),
            started: utc(secs),
            boot_id: boot_id(),
            pid_start: pid_start(pid),
            pid_ns: pid_ns(),
            token: format!(
                "{pid}-{n}-{}",
                SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .map_or(0, |d| d.as_nanos())
            ),
        };
        let mut text = serde_json::to_vec_pretty(&holder).map_err(|e| Error::BadInput {
            what: "lock",
            expected: "serializable".into(),
            found: e.to_string(),
        })?;
        text.push(b'\n');
        // Until it is ours, a failure removes what was created.
        let mut lock = Lock {
            path: path.clone(),
            text: Vec::new(),
            created,
            lost: Arc::new(AtomicBool::new(false)),
            stop: None,
            beat: None,
        };
        let temp = dir.join(format!("{LOCK}.tmp-{pid}-{n}"));
        std::fs::write(&temp, &text).map_err(|e| {
            crate::safe_write::write_error(&temp, format!("cannot write the lock: {e}"))
        })?;
        let taken = lock.take(&temp, &text, break_lock);
        let _ = std::fs::remove_file(&temp);
        taken?;
        lock.text = text;
        lock.start_heartbeat();
        Ok(lock)
    }

    /// Puts `temp` (holding `text`) in place as the lock, taking over a
    /// stale one (or any, with `break_lock`).
    fn take(&self, temp: &Path, text: &[u8], break_lock: bool) -> Result<()> {
        let dir = self.path.parent().unwrap_or(Path::new("."));
        for attempt in 0..8 {
            match std::fs::hard_link(temp, &self.path) {
                Ok(()) => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(_) => {
                    // No hard links here: create_new, then the contents.
                    match std::fs::OpenOptions::new()
                        .write(true)
                        .create_new(true)
                        .open(&self.path)
                    {
                        Ok(mut f) => {
                            use std::io::Write as _;
                            return f.write_all(text).and_then(|()| f.sync_all()).map_err(|e| {
                                let _ = std::fs::remove_file(&self.path);
                                crate::safe_write::write_error(
                                    &self.path,
                                    format!("cannot write the lock: {e}"),
                                )
                            });
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                        Err(e) => {
                            return Err(crate::safe_write::write_error(
                                &self.path,
                                format!("cannot create the lock: {e}"),
                            ))
                        }
                    }
                }
            }
            // A lock is there: whose?
            let Ok(found) = std::fs::read(&self.path) else {
                // Removed meanwhile: try again.
                continue;
            };
            if found == text {
                // Ours after all (an NFS link whose reply was lost and
                // retried answers "exists").
                return Ok(());
            }
            let why = match judge(&self.path, &found) {
                Found::Held(why) if !break_lock => {
                    return Err(lock_error(
                        dir,
                        format!(
                            "is being written by another run: {why} (lock file {}). Wait for it to finish; if it is gone (crashed, killed), run again with --break-lock (a lock whose holder ran on this host and is gone, or whose heartbeat stopped {} min ago, is taken over by itself)",
                            self.path.display(),
                            STALE_AFTER.as_secs() / 60
                        ),
                    ))
                }
                Found::Held(why) => format!("removed the lock (--break-lock): {why}"),
                Found::Stale(why) => format!("took over a stale lock: {why}"),
            };
            // Moved aside atomically, then checked: if another run took it
            // over meanwhile, what was moved is its fresh lock, put back.
            let grave = dir.join(format!(
                "{LOCK}.stale-{}-{attempt}-{}",
                std::process::id(),
                LOCKS.fetch_add(1, Ordering::Relaxed)
            ));
            if std::fs::rename(&self.path, &grave).is_err() {
                continue;
            }
            match std::fs::read(&grave) {
                Ok(moved) if moved == found => {
                    eprintln!("note: {}: {why}", dir.display());
                }
                _ => {
                    let _ = std::fs::hard_link(&grave, &self.path);
                }
            }
            let _ = std::fs::remove_file(&grave);
        }
        Err(lock_error(
            dir,
            format!(
                "cannot take the lock {}: other runs keep taking it",
                self.path.display()
            ),
        ))
    }

    fn start_heartbeat(&mut self) {
        let (tx, rx) = mpsc::channel::<()>();
        let (path, text, lost) = (self.path.clone(), self.text.clone(), self.lost.clone());
        let beat = std::thread::Builder::new()
            .name("interaug-lock".into())
            .spawn(move || {
                while let Err(mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(HEARTBEAT) {
                    if std::fs::read(&path).ok().as_deref() != Some(&text[..]) {
                        lost.store(true, Ordering::Relaxed);
                        return;
                    }
                    let touched = std::fs::OpenOptions::new()
                        .write(true)
                        .open(&path)
                        .and_then(|f| f.set_modified(SystemTime::now()));
                    drop(touched);
                }
            });
        if let Ok(beat) = beat {
            self.stop = Some(tx);
            self.beat = Some(beat);
        }
    }

    /// An error if another run took the lock over (after this run's
    /// heartbeat stopped, or with `--break-lock`): the run must stop
    /// writing.
    pub fn check(&self) -> Result<()> {
        if !self.lost.load(Ordering::Relaxed) {
            return Ok(());
        }
        let dir = self.path.parent().unwrap_or(Path::new("."));
        let now = std::fs::read(&self.path)
            .ok()
            .and_then(|t| serde_json::from_slice::<Holder>(&t).ok())
            .map_or("another run".to_owned(), |h| h.to_string());
        Err(lock_error(
            dir,
            format!("its lock was taken over by {now}; this run stops (run it again when that one is done: it resumes)"),
        ))
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(b) = self.beat.take() {
            let _ = b.join();
        }
        if !self.text.is_empty()
            && std::fs::read(&self.path).ok().as_deref() == Some(&self.text[..])
        {
            let _ = std::fs::remove_file(&self.path);
        }
        for d in self.created.drain(..).rev() {
            let _ = std::fs::remove_dir(&d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates() {
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc(1_798_014_723), "2026-12-23T08:32:03Z");
    }

    #[test]
    fn a_gone_process_is_stale_only_where_it_can_be_looked_up() {
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        child.wait().unwrap();
        let d = std::env::temp_dir().join(format!("interaug-lock-judge-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let path = d.join(LOCK);
        let holder = |boot: Option<String>| Holder {
            command: "augment".into(),
            pid,
            host: host_name(),
            started: utc(0),
            boot_id: boot,
            pid_start: Some(1),
            pid_ns: pid_ns(),
            token: "t".into(),
        };
        let judged = |h: &Holder| {
            let text = serde_json::to_vec(h).unwrap();
            std::fs::write(&path, &text).unwrap();
            judge(&path, &text)
        };
        // Here: the pid runs no more (or is another process now).
        match judged(&holder(boot_id())) {
            Found::Stale(why) => assert!(why.contains("no longer running"), "{why}"),
            Found::Held(why) => panic!("{why}"),
        }
        // Another boot of a host of this name: only its heartbeat tells.
        match judged(&holder(Some("another-boot".into()))) {
            Found::Held(why) => assert!(why.contains("heartbeat"), "{why}"),
            Found::Stale(why) => panic!("{why}"),
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn this_process_is_running_and_its_lock_is_held() {
        let me = std::process::id();
        assert!(pid_start(me).is_some());
        let d = std::env::temp_dir().join(format!("interaug-lock-unit-{me}"));
        let _ = std::fs::remove_dir_all(&d);
        let lock = Lock::acquire(&d, "augment", false).unwrap();
        let text = std::fs::read(d.join(LOCK)).unwrap();
        assert!(matches!(judge(&d.join(LOCK), &text), Found::Held(_)));
        let e = Lock::acquire(&d, "augment", false).unwrap_err().to_string();
        assert!(e.contains(&format!("pid {me} on host")), "{e}");
        lock.check().unwrap();
        drop(lock);
        // The folder it made, empty, is gone with the lock.
        assert!(!d.exists());
    }
}
