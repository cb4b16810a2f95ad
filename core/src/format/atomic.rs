//! Files written under a temporary name beside the target and renamed only when complete,
//! so a failed or interrupted run never leaves a truncated file under the name asked for.

use crate::error::{Error, Result};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Temporary files not yet committed, so an interrupt (Ctrl-C) can remove them. Touched only
/// when a file is created, committed or dropped: never on the simulation's hot path.
pub(super) static PENDING: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

pub(super) fn pending() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // A panic while holding this lock leaves a list that is still usable.
    PENDING.lock().unwrap_or_else(|e| e.into_inner())
}

/// Remove every temporary file not yet committed (called on interrupt).
pub fn remove_pending() {
    for p in pending().drain(..) {
        let _ = std::fs::remove_file(p);
    }
}

/// A file written under a temporary name and renamed over the target by [`AtomicFile::commit`].
/// Dropped without commit, or interrupted (see [`remove_pending`]), it removes the temporary
/// file.
pub struct AtomicFile {
    target: PathBuf,
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
    /// Bytes appended so far, and the first of them not yet handed to the disk.
    written: u64,
    handed: u64,
}

/// Written bytes are handed to the disk in runs of at least this many (see
/// [`AtomicFile::write_all`]).
pub(super) const HAND_EVERY: u64 = 1 << 20;

/// Where the bytes for a target go: straight into it, or into a temporary file renamed over
/// the regular file it names.
pub(super) enum Place {
    /// Not a regular file (`/dev/null`, a named pipe, a terminal): written in place. Renaming
    /// over it would replace the device with a file (as root, `--out /dev/null` once turned
    /// the machine's null device into a regular file that every later process read back).
    Direct,
    /// A regular file, or a name not yet taken: the file to rename over, with symbolic links
    /// followed, so that a link keeps pointing where it pointed and the file it names is the
    /// one replaced.
    Beside(PathBuf),
}

/// How `target` is written (see [`Place`]). A name under `/dev` or `/proc` that exists is
/// written in place whatever it leads to: `/dev/stdout` of a run whose output the shell sent
/// to a file is that file's open descriptor, which a rename would leave behind.
pub(super) fn place(target: &Path) -> Place {
    let system = target.starts_with("/dev") || target.starts_with("/proc");
    match std::fs::metadata(target) {
        Ok(m) if system || (!m.is_file() && !m.is_dir()) => Place::Direct,
        Ok(_) => Place::Beside(std::fs::canonicalize(target).unwrap_or_else(|_| target.into())),
        Err(_) => Place::Beside(target.into()),
    }
}

/// The descriptor of this process that `target` names (`/dev/stdout`, `/dev/fd/N`,
/// `/proc/self/fd/N`), if it names one.
fn own_descriptor(target: &Path) -> Option<i32> {
    let s = target.to_str()?;
    match s {
        "/dev/stdin" => Some(0),
        "/dev/stdout" => Some(1),
        "/dev/stderr" => Some(2),
        _ => s
            .strip_prefix("/dev/fd/")
            .or_else(|| s.strip_prefix("/proc/self/fd/"))
            .and_then(|n| n.parse().ok()),
    }
}

/// A new descriptor for the open file behind `fd`, sharing its offset: opening the name
/// afresh would start at byte 0 of a file the shell sent stdout to, and the run's state and
/// its summary would overwrite each other.
fn shared_descriptor(fd: i32) -> std::io::Result<File> {
    use std::os::fd::FromRawFd as _;
    // SAFETY: F_DUPFD_CLOEXEC reads no memory of ours; it fails (-1) on a descriptor that is
    // not open.
    let dup = unsafe { libc::fcntl(fd, libc::F_DUPFD_CLOEXEC, 0) };
    if dup < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `dup` is a descriptor just made for this file alone, owned by nothing else.
    Ok(unsafe { File::from_raw_fd(dup) })
}

impl AtomicFile {
    /// Create the temporary file beside `target` (or open `target` itself, where it is not a
    /// regular file, such as a device or a named pipe).
    pub fn create(target: &Path) -> Result<Self> {
        let real = match place(target) {
            Place::Direct => {
                let f = match own_descriptor(target) {
                    Some(fd) => shared_descriptor(fd),
                    None => std::fs::OpenOptions::new().write(true).open(target),
                }
                .map_err(|e| Error::io(target, e))?;
                return Ok(AtomicFile {
                    target: target.to_path_buf(),
                    tmp: target.to_path_buf(),
                    out: Some(BufWriter::with_capacity(1 << 16, f)),
                    written: 0,
                    handed: 0,
                });
            }
            Place::Beside(real) => real,
        };
        let target = real.as_path();
        let name = target
            .file_name()
            .ok_or_else(|| Error::Usage(format!("{}: not a file name", target.display())))?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".tmp{}", std::process::id()));
        let tmp = target.with_file_name(tmp_name);
        let f = File::create(&tmp).map_err(|e| Error::io(target, e))?;
        pending().push(tmp.clone());
        Ok(AtomicFile {
            target: target.to_path_buf(),
            tmp,
            // Small, so that a writer's large pieces (chunks of a state) bypass it uncopied.
            out: Some(BufWriter::with_capacity(1 << 16, f)),
            written: 0,
            handed: 0,
        })
    }

    /// Append bytes. Every HAND_EVERY bytes, the ones written so far are handed to the disk
    /// (Linux's `sync_file_range` with `SYNC_FILE_RANGE_WRITE`, which starts the writing and
    /// does not wait for it), so the sync at [`AtomicFile::commit`] waits for the last run
    /// only: on a disk of about 300 MB/s, an fsync after 6 MB took 15 ms.
    pub fn write_all(&mut self, bytes: &[u8]) -> Result<()> {
        let direct = self.direct();
        let out = self.out.as_mut().expect("not yet committed");
        out.write_all(bytes)
            .map_err(|e| Error::io(&self.target, e))?;
        self.written += bytes.len() as u64;
        if self.written - self.handed >= HAND_EVERY && !direct {
            // What the buffer holds is not in the file yet.
            let held = out.buffer().len() as u64;
            hand_to_disk(out.get_ref(), self.handed, self.written - held);
            self.handed = self.written - held;
        }
        Ok(())
    }

    /// Whether the bytes go straight into the target ([`Place::Direct`]).
    fn direct(&self) -> bool {
        self.tmp == self.target
    }

    /// Flush, sync and rename over the target (a target written in place is flushed only: a
    /// device or pipe has nothing to sync or rename).
    pub fn commit(mut self) -> Result<()> {
        let out = self.out.take().expect("committed once");
        let f = out
            .into_inner()
            .map_err(|e| Error::io(&self.target, e.into_error()))?;
        if self.direct() {
            return Ok(());
        }
        f.sync_all().map_err(|e| Error::io(&self.target, e))?;
        drop(f);
        rename_into_place(&self.tmp, &self.target)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.out.take().is_some() && !self.direct() {
            let _ = std::fs::remove_file(&self.tmp);
            pending().retain(|p| p != &self.tmp);
        }
    }
}

/// Rename the complete temporary file `tmp` over `target` (removing it if that fails) and
/// forget it as pending.
fn rename_into_place(tmp: &Path, target: &Path) -> Result<()> {
    let done = std::fs::rename(tmp, target).map_err(|e| Error::io(target, e));
    if done.is_err() {
        let _ = std::fs::remove_file(tmp);
    }
    pending().retain(|p| p != tmp);
    done
}

/// Start the disk writing bytes `from..to` of `f`, without waiting for it. A hint only: where
/// it fails or the system has no such call, the sync at the end writes them as before.
pub(super) fn hand_to_disk(f: &File, from: u64, to: u64) {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd as _;
        // SAFETY: a system call on an open descriptor that `f` owns for the call's length;
        // it reads no memory of ours.
        unsafe {
            libc::sync_file_range(
                f.as_raw_fd(),
                from as libc::off64_t,
                (to - from) as libc::off64_t,
                libc::SYNC_FILE_RANGE_WRITE,
            )
        };
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (f, from, to);
}

/// A file that the ranks of a distributed run write at once, each its pieces at their own
/// offsets (positioned writes), under a temporary name beside the target: rank 0 creates it
/// and, when every rank has written and flushed, renames it over the target
/// ([`SharedFile::commit`]). Dropped uncommitted on rank 0, or interrupted, it is removed, so a
/// failed write on any rank leaves no file behind once the ranks agree to stop.
pub struct SharedFile {
    target: PathBuf,
    tmp: PathBuf,
    file: Option<File>,
    /// Whether this process created the file (and so renames or removes it).
    owner: bool,
}

impl SharedFile {
    /// Create the temporary file beside `target` (on the rank that will rename it).
    pub fn create(target: &Path) -> Result<Self> {
        let tmp = AtomicFile::create(target)?;
        if tmp.direct() {
            // Written in place (a device): the ranks open the target itself, and nobody
            // renames or removes it.
            let mut tmp = tmp;
            let f = tmp.out.take().expect("just opened").into_inner();
            let f = f.map_err(|e| Error::io(target, e.into_error()))?;
            return Ok(SharedFile {
                target: tmp.target.clone(),
                tmp: tmp.tmp.clone(),
                file: Some(f),
                owner: false,
            });
        }
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(&tmp.tmp)
            .map_err(|e| Error::io(target, e))?;
        let out = SharedFile {
            target: tmp.target.clone(),
            tmp: tmp.tmp.clone(),
            file: Some(f),
            owner: true,
        };
        // The `AtomicFile` made the name and registered it for removal on interrupt; with its
        // writer gone, dropping it leaves the file to this one.
        let mut tmp = tmp;
        tmp.out = None;
        Ok(out)
    }

    /// Open the temporary file `tmp` that another rank created for `target`.
    pub fn open(target: &Path, tmp: &Path) -> Result<Self> {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(tmp)
            .map_err(|e| Error::io(target, e))?;
        Ok(SharedFile {
            target: target.to_path_buf(),
            tmp: tmp.to_path_buf(),
            file: Some(f),
            owner: false,
        })
    }

    /// The file it becomes at the commit.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The temporary name (for the other ranks to [`SharedFile::open`]).
    pub fn tmp(&self) -> &Path {
        &self.tmp
    }

    /// Write `bytes` at byte `at`.
    pub fn write_at(&self, bytes: &[u8], at: u64) -> Result<()> {
        use std::os::unix::fs::FileExt as _;
        let f = self.file.as_ref().expect("open until committed");
        f.write_all_at(bytes, at)
            .map_err(|e| Error::io(&self.target, e))
    }

    /// Hand this rank's writes to the disk and wait for them (every rank, before the one that
    /// renames learns that all have written).
    pub fn flush(&self) -> Result<()> {
        if self.tmp == self.target {
            // Written in place (a device): nothing to sync.
            return Ok(());
        }
        let f = self.file.as_ref().expect("open until committed");
        f.sync_data().map_err(|e| Error::io(&self.target, e))
    }

    /// Rename over the target (the owner; other ranks just close). Call when every rank has
    /// flushed.
    pub fn commit(mut self) -> Result<()> {
        drop(self.file.take());
        if !self.owner {
            return Ok(());
        }
        self.owner = false;
        rename_into_place(&self.tmp, &self.target)
    }
}

impl Drop for SharedFile {
    fn drop(&mut self) {
        if self.owner {
            let _ = std::fs::remove_file(&self.tmp);
            pending().retain(|p| p != &self.tmp);
        }
    }
}
