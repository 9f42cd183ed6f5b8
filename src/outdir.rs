//! The output directory of a run, written as one set.
//!
//! Every file of a run (its document and plots) is written into a staging
//! directory beside `--out` (`.NAME.volley-PID-NANOS`, in the same parent,
//! so on the same file system), each file synced, then the staging
//! directory is synced and put in place as a whole: exchanged atomically
//! with an existing `--out` (`renameat2(RENAME_EXCHANGE)`, after which the
//! old set is removed), or renamed to it when there is none. A reader, a
//! kill or a full disk never leaves a mix of two runs' files, and no stale
//! plot of an earlier run survives.
//!
//! Runs on the same `--out` are serialised by an advisory lock (`flock`)
//! on `.NAME.volley.lock` beside it, taken before the work: a second run
//! says that it waits, and waits. Staging directories left by a killed run
//! are removed under the lock.
//!
//! Because the directory is replaced as a whole, `--out` must be new or
//! hold only Volley's outputs ([`OUTPUT_FILES`]); anything else in it is
//! refused before any work ([`check`]), as are a path too long for the
//! system, a dangling symbolic link, and a place that cannot be written.

use std::fs::File;
use std::path::{Path, PathBuf};

/// The files a run may write into its output directory: a document and
/// the plots (`crate::plots::PLOT_FILES`).
pub const OUTPUT_FILES: &[&str] = &[
    "plan.json",
    "evaluation.json",
    "simulation.json",
    "juggle.json",
    "juggle.svg",
    "ball_paths.svg",
    "quad_states.svg",
    "inputs.svg",
    "tracking.svg",
    "strobe.svg",
    "replay.html",
];

/// Longest path the system takes, bytes (`PATH_MAX`, with its NUL).
const MAX_PATH: usize = 4095;
/// Longest file name the system takes, bytes (`NAME_MAX`).
const MAX_NAME: usize = 255;

/// Why `--out` cannot be used (bad input: exit 2), or the output set could
/// not be written or put in place (exit 1).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OutDirError {
    /// `--out` cannot be an output directory.
    #[error("--out = {}: expected a directory Volley can create and write ({why})", shortened(.out))]
    Bad {
        /// `--out` as given.
        out: PathBuf,
        /// Why not.
        why: String,
    },
    /// An I/O error while locking, staging or putting the set in place.
    #[error("{}: {what}: {error}", .path.display())]
    Io {
        /// The path concerned.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The error.
        error: std::io::Error,
    },
}

/// A path as a message shows it: in full up to 200 bytes, else its first
/// 100 characters and `...`.
fn shortened(path: &Path) -> String {
    let shown = path.display().to_string();
    if shown.len() <= 200 {
        shown
    } else {
        let head: String = shown.chars().take(100).collect();
        format!("{head}...")
    }
}

impl OutDirError {
    /// Whether the error is bad input (exit 2) rather than a failure (exit 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, OutDirError::Bad { .. })
    }
}

/// A checked `--out`: where the set goes, and where its lock and staging
/// directories live.
#[derive(Debug, Clone)]
pub struct Target {
    /// `--out` as given (for messages).
    given: PathBuf,
    /// The directory the set becomes: absolute, symbolic links resolved.
    path: PathBuf,
    /// Its parent.
    parent: PathBuf,
    /// Its file name.
    name: std::ffi::OsString,
}

/// Checks `--out` before any work (module documentation): nothing is
/// created.
///
/// # Errors
/// [`OutDirError::Bad`] saying why `out` cannot be the output directory.
pub fn check(out: &Path) -> Result<Target, OutDirError> {
    let bad = |why: String| OutDirError::Bad {
        out: out.to_path_buf(),
        why,
    };
    use std::os::unix::ffi::OsStrExt as _;
    if out.as_os_str().is_empty() {
        return Err(bad("it is empty".into()));
    }
    let absolute = std::path::absolute(out).map_err(|e| bad(format!("{e}")))?;
    if absolute.as_os_str().len() > MAX_PATH {
        return Err(bad(format!(
            "the path is {} bytes long, longer than the system's {MAX_PATH}",
            absolute.as_os_str().len()
        )));
    }
    if let Some(long) = absolute
        .components()
        .map(|c| c.as_os_str())
        .find(|c| c.len() > MAX_NAME)
    {
        let head: String = String::from_utf8_lossy(long.as_bytes())
            .chars()
            .take(20)
            .collect();
        return Err(bad(format!(
            "a component of it ({head}...) is {} bytes long, longer than the system's {MAX_NAME}",
            long.len()
        )));
    }
    if absolute.starts_with("/proc") || absolute.starts_with("/sys") || absolute.starts_with("/dev")
    {
        return Err(bad("it is under /proc, /sys or /dev".into()));
    }
    // The nearest existing ancestor (or `out` itself); a dangling link on
    // the way is named.
    let mut existing = absolute.as_path();
    loop {
        match std::fs::symlink_metadata(existing) {
            Ok(meta) if meta.file_type().is_symlink() && !existing.exists() => {
                let to = std::fs::read_link(existing)
                    .map_or("?".to_owned(), |p| p.display().to_string());
                return Err(bad(format!(
                    "{} is a symbolic link to {to}, which does not exist",
                    existing.display()
                )));
            }
            Ok(_) => break,
            Err(_) => match existing.parent() {
                Some(parent) => existing = parent,
                None => return Err(bad("no part of it exists".into())),
            },
        }
    }
    if !existing.is_dir() {
        let why = if existing == absolute {
            "it exists and is not a directory".to_string()
        } else {
            format!("{} is not a directory", existing.display())
        };
        return Err(bad(why));
    }
    let path = if existing == absolute {
        std::fs::canonicalize(&absolute).map_err(|e| bad(format!("{e}")))?
    } else {
        let real = std::fs::canonicalize(existing).map_err(|e| bad(format!("{e}")))?;
        let rest = absolute.strip_prefix(existing).unwrap_or(Path::new(""));
        if rest
            .components()
            .any(|c| !matches!(c, std::path::Component::Normal(_)))
        {
            return Err(bad("its missing part holds `.` or `..`".into()));
        }
        real.join(rest)
    };
    let (Some(parent), Some(name)) = (path.parent(), path.file_name()) else {
        return Err(bad("it is the root directory".into()));
    };
    // Replacing the working directory (or one holding it) would leave the
    // user in a removed directory.
    if std::env::current_dir()
        .and_then(std::fs::canonicalize)
        .is_ok_and(|cwd| cwd.starts_with(&path))
    {
        return Err(bad(
            "it is the working directory or holds it; a run replaces the whole directory".into(),
        ));
    }
    let target = Target {
        given: out.to_path_buf(),
        path: path.clone(),
        parent: parent.to_path_buf(),
        name: name.to_owned(),
    };
    // The set replaces the directory: it may hold only Volley's outputs.
    if path.is_dir() {
        let entries = std::fs::read_dir(&path).map_err(|e| bad(format!("cannot list it: {e}")))?;
        for entry in entries {
            let entry = entry.map_err(|e| bad(format!("cannot list it: {e}")))?;
            let file = entry.file_name();
            let file = file.to_string_lossy();
            if !is_output(&file) {
                return Err(bad(format!(
                    "it holds `{file}`, which is not one of Volley's outputs; a run replaces \
                     the whole directory: name a new one or an earlier run's"
                )));
            }
        }
    }
    // Its parent (or the nearest existing ancestor) must be writable: the
    // lock and the staging directory live there.
    let mut writable = parent;
    while !writable.exists() {
        match writable.parent() {
            Some(p) => writable = p,
            None => return Err(bad("no part of it exists".into())),
        }
    }
    crate::output::probe_writable(writable)
        .map_err(|e| bad(format!("cannot write in {}: {e}", writable.display())))?;
    Ok(target)
}

/// Whether `file` is one of Volley's outputs or a temporary file of one
/// (`.plan.json.tmp`).
fn is_output(file: &str) -> bool {
    let base = file
        .strip_prefix('.')
        .and_then(|f| f.strip_suffix(".tmp"))
        .unwrap_or(file);
    OUTPUT_FILES.contains(&base)
}

impl Target {
    /// Whether `file` (an input of the run) lies inside the directory
    /// that the run will replace.
    pub fn holds(&self, file: &Path) -> bool {
        std::fs::canonicalize(file).is_ok_and(|f| f.starts_with(&self.path))
    }

    /// `--out` as given.
    pub fn given(&self) -> &Path {
        &self.given
    }

    /// Takes the lock of the directory (waiting, with a note on standard
    /// error, while another run holds it), removes staging directories a
    /// killed run left, and creates this run's staging directory.
    ///
    /// # Errors
    /// [`OutDirError::Io`] when the parent, the lock or the staging
    /// directory cannot be made.
    pub fn open(self) -> Result<OutDir, OutDirError> {
        let io = |path: &Path, what, error| OutDirError::Io {
            path: path.to_path_buf(),
            what,
            error,
        };
        std::fs::create_dir_all(&self.parent).map_err(|e| io(&self.parent, "cannot create", e))?;
        let lock_path = self.sibling("volley.lock");
        let lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .map_err(|e| io(&lock_path, "cannot open the lock", e))?;
        use rustix::fs::{flock, FlockOperation};
        if flock(&lock, FlockOperation::NonBlockingLockExclusive).is_err() {
            use std::io::Write as _;
            let _ = writeln!(
                std::io::stderr(),
                "note: another volley run is writing {}; waiting for it to finish",
                self.given.display()
            );
            flock(&lock, FlockOperation::LockExclusive)
                .map_err(|e| io(&lock_path, "cannot lock", e.into()))?;
        }
        // Under the lock no other run is staging here: what is left is a
        // killed run's.
        let prefix = self.staging_prefix();
        if let Ok(entries) = std::fs::read_dir(&self.parent) {
            for entry in entries.flatten() {
                let name = entry.file_name();
                if name.to_string_lossy().starts_with(&prefix) {
                    let _ = std::fs::remove_dir_all(entry.path());
                }
            }
        }
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let staging = self
            .parent
            .join(format!("{prefix}{}-{nanos}", std::process::id()));
        std::fs::create_dir(&staging).map_err(|e| io(&staging, "cannot create", e))?;
        Ok(OutDir {
            target: self,
            staging,
            _lock: lock,
            committed: false,
        })
    }

    /// `.NAME.suffix` in the parent.
    fn sibling(&self, suffix: &str) -> PathBuf {
        self.parent
            .join(format!(".{}.{suffix}", self.name.to_string_lossy()))
    }

    fn staging_prefix(&self) -> String {
        format!(".{}.volley-", self.name.to_string_lossy())
    }
}

/// An output directory being written: files go into [`OutDir::dir`], and
/// [`OutDir::commit`] puts them in place as one set. Dropped without a
/// commit, it removes what was staged and leaves `--out` as it was.
#[derive(Debug)]
pub struct OutDir {
    target: Target,
    staging: PathBuf,
    _lock: File,
    committed: bool,
}

impl OutDir {
    /// Where this run's files are written until the commit.
    pub fn dir(&self) -> &Path {
        &self.staging
    }

    /// The directory the set becomes.
    pub fn target(&self) -> &Path {
        &self.target.path
    }

    /// `--out` as given, for messages.
    pub fn given(&self) -> &Path {
        &self.target.given
    }

    /// Syncs every staged file and the staging directory, then puts the
    /// set in place (module documentation) and syncs the parent.
    ///
    /// # Errors
    /// [`OutDirError::Io`]; `--out` is then as it was.
    pub fn commit(mut self) -> Result<(), OutDirError> {
        let io = |path: &Path, what, error| OutDirError::Io {
            path: path.to_path_buf(),
            what,
            error,
        };
        let entries =
            std::fs::read_dir(&self.staging).map_err(|e| io(&self.staging, "cannot list", e))?;
        for entry in entries {
            let entry = entry.map_err(|e| io(&self.staging, "cannot list", e))?;
            File::open(entry.path())
                .and_then(|f| f.sync_all())
                .map_err(|e| io(&entry.path(), "cannot sync", e))?;
        }
        sync_dir(&self.staging).map_err(|e| io(&self.staging, "cannot sync", e))?;
        let target = &self.target.path;
        use rustix::fs::{renameat_with, RenameFlags, CWD};
        if target.is_dir() {
            match renameat_with(CWD, &self.staging, CWD, target, RenameFlags::EXCHANGE) {
                // The staging path now holds the earlier run's set.
                Ok(()) => {}
                // A file system without an atomic exchange: the earlier
                // set is moved aside, then the new one in.
                Err(rustix::io::Errno::INVAL | rustix::io::Errno::NOSYS) => {
                    let aside = self
                        .target
                        .sibling(&format!("volley-old-{}", std::process::id()));
                    std::fs::rename(target, &aside)
                        .map_err(|e| io(target, "cannot move the earlier outputs aside", e))?;
                    if let Err(e) = std::fs::rename(&self.staging, target) {
                        let _ = std::fs::rename(&aside, target);
                        return Err(io(target, "cannot put the new outputs in place", e));
                    }
                    let _ = std::fs::remove_dir_all(&aside);
                }
                Err(e) => return Err(io(target, "cannot put the new outputs in place", e.into())),
            }
        } else {
            renameat_with(CWD, &self.staging, CWD, target, RenameFlags::NOREPLACE)
                .map_err(|e| io(target, "cannot put the new outputs in place", e.into()))?;
        }
        self.committed = true;
        let _ = std::fs::remove_dir_all(&self.staging);
        sync_dir(&self.target.parent).map_err(|e| io(&self.target.parent, "cannot sync", e))?;
        Ok(())
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// `fsync` of a directory (its entries' names).
fn sync_dir(dir: &Path) -> std::io::Result<()> {
    File::open(dir)?.sync_all()
}
