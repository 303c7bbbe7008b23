//! Output files that appear only when complete.
//!
//! [`AtomicFile`] writes to a temporary file in the target's directory and renames it onto
//! the target in [`AtomicFile::commit`], after the last buffer is flushed and the data is
//! synced, every error checked; dropped without a commit, the temporary file is removed. A
//! reader never sees a half-written output, and a failed run leaves nothing.
//!
//! - **Names.** A temporary is `.NAME.PID.XXXXXX.hdrtm-tmp` beside the target (`NAME` cut to
//!   fit the file system's 255-byte limit on names, so any name the file system accepts
//!   works). A run killed by `SIGKILL` cannot remove its temporaries; the next
//!   [`AtomicFile::create`] of the same target removes those whose owner process is gone,
//!   never those of a live (concurrent) run.
//! - **Signals.** Every temporary of the process is registered; a signal handler calls
//!   [`remove_temporaries_and_exit`], which removes them and exits without letting a rename
//!   slip through in between.
//! - **Modes.** A new output gets `0666 & ~umask`, as any program's files; a replaced output
//!   keeps its permission bits.
//! - **Durability without the wait.** The data is synced before the rename, so that a crash
//!   cannot leave the target empty or torn. Syncing 10 MB at the end took 16 ms here, about a
//!   tenth of a whole run; so every [`WRITEBACK`] bytes a background thread syncs what is
//!   written so far while the encoder goes on, and the final sync has only the tail left. A
//!   background sync's error fails every later write and the commit.
//! - **Standard output.** The target `-` is standard output: the output is written to an
//!   anonymous temporary file (seekable, for PFM and OpenEXR, and never left behind) and
//!   copied to standard output only when complete. A file named `-` is written as `./-`.

use crate::{Error, Result};
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use tempfile::TempPath;

/// Suffix of every temporary output file.
pub const TEMP_SUFFIX: &str = ".hdrtm-tmp";

/// What errors name when the target is standard output.
pub const STDOUT_NAME: &str = "<standard output>";

/// The longest file name (bytes) the common file systems accept (ext4, XFS, btrfs, APFS,
/// NTFS in UTF-16 units).
const NAME_MAX: usize = 255;

/// Random characters in a temporary's name.
const RAND_CHARS: usize = 6;

/// Size of the write buffers.
const BUFFER: usize = 1 << 20;

/// Bytes written to a temporary between its background syncs (see the module's text).
pub const WRITEBACK: u64 = 4 << 20;

/// The temporaries of this process that exist now, by id.
static LIVE: Mutex<Vec<(u64, PathBuf)>> = Mutex::new(Vec::new());
static NEXT_ID: AtomicU64 = AtomicU64::new(0);

fn live() -> MutexGuard<'static, Vec<(u64, PathBuf)>> {
    LIVE.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Removes every temporary output file of this process and exits with `code`, holding the
/// registry so that no [`AtomicFile::commit`] can rename one in between. For signal handlers
/// (from a thread, not from the signal context) and fatal errors such as a closed pipe.
pub fn remove_temporaries_and_exit(code: i32) -> ! {
    let guard = live();
    for (_, p) in guard.iter() {
        let _ = std::fs::remove_file(p);
    }
    std::process::exit(code)
}

/// Where a committed file goes.
#[derive(Debug)]
enum Dest {
    /// Renamed onto `target`.
    Path { tmp: TempPath, id: u64 },
    /// Copied to standard output (the temporary is anonymous).
    Stdout,
}

/// A temporary's file, whose data is synced by a background thread each time another
/// [`WRITEBACK`] bytes have been written (when the previous sync has finished), so that the
/// sync before the rename finds little left to write. A background sync's error is kept and
/// returned by every later write, flush and [`Early::wait`]: the descriptors share one open
/// file, whose error the final sync might no longer see.
#[derive(Debug)]
struct Early {
    file: File,
    /// Whether to sync early at all (not for an anonymous temporary: it is never synced; not
    /// for a file being abandoned).
    enabled: bool,
    unsynced: u64,
    sync: Option<std::thread::JoinHandle<std::io::Result<()>>>,
    failed: Option<std::io::Error>,
    /// Background syncs started, for the tests.
    #[cfg(test)]
    started: u64,
}

impl Early {
    fn new(file: File, enabled: bool) -> Self {
        Early {
            file,
            enabled,
            unsynced: 0,
            sync: None,
            failed: None,
            #[cfg(test)]
            started: 0,
        }
    }

    /// The kept error, if a background sync failed.
    fn kept(&self) -> std::io::Result<()> {
        match &self.failed {
            Some(e) => Err(std::io::Error::new(e.kind(), e.to_string())),
            None => Ok(()),
        }
    }

    /// Waits for the background sync, if one runs; the error of any that failed.
    fn wait(&mut self) -> std::io::Result<()> {
        if let Some(h) = self.sync.take() {
            let done = h
                .join()
                .unwrap_or_else(|_| Err(std::io::Error::other("the background sync panicked")));
            if let Err(e) = done {
                self.failed.get_or_insert(e);
            }
        }
        self.kept()
    }

    /// Starts a background sync if enough is unsynced, none runs and none failed.
    fn maybe_sync(&mut self) {
        if !self.enabled
            || self.unsynced < WRITEBACK
            || self.sync.as_ref().is_some_and(|h| !h.is_finished())
            || self.wait().is_err()
        {
            return;
        }
        self.unsynced = 0;
        // No descriptor or thread to be had: the final sync does all the work, as it would
        // without this, so neither is an error.
        let Ok(file) = self.file.try_clone() else {
            return;
        };
        self.sync = std::thread::Builder::new()
            .name("hdrtm-sync".into())
            .spawn(move || file.sync_data())
            .ok();
        #[cfg(test)]
        {
            self.started += u64::from(self.sync.is_some());
        }
    }
}

impl Write for Early {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.kept()?;
        let n = self.file.write(buf)?;
        self.unsynced += n as u64;
        self.maybe_sync();
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.kept()?;
        self.file.flush()
    }
}

impl Seek for Early {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.file.seek(pos)
    }
}

impl Drop for Early {
    fn drop(&mut self) {
        // Not left running past the file (which may be about to be removed).
        let _ = self.wait();
    }
}

/// The first error of the [`Sink`]s of one file, reported by [`AtomicFile::commit`].
type ErrorSlot = Arc<Mutex<Option<std::io::Error>>>;

/// A temporary file that becomes `target` on [`AtomicFile::commit`].
#[derive(Debug)]
pub struct AtomicFile {
    out: Option<BufWriter<Early>>,
    dest: Option<Dest>,
    target: PathBuf,
    sink_error: ErrorSlot,
    /// One count per live [`Sink`], plus this one.
    sinks: Arc<()>,
}

impl AtomicFile {
    /// Creates a temporary file beside `target` (or an anonymous one for `-`, standard
    /// output). Fails with the target's path if its directory does not exist or is not
    /// writable.
    pub fn create(target: &Path) -> Result<Self> {
        if target.as_os_str() == "-" {
            let file = tempfile::tempfile().map_err(|e| Error::io(Path::new(STDOUT_NAME), e))?;
            return Ok(Self::with(file, Dest::Stdout, PathBuf::from(STDOUT_NAME)));
        }
        let dir = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let short = temp_stem(target);
        remove_stale(dir, &short);
        // Created and registered under the registry's lock: a signal handled in between
        // would otherwise leave a temporary that no one knows to remove.
        let mut reg = live();
        let (file, tmp) = create_temp(dir, &short).map_err(|e| Error::io(target, e))?;
        let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
        reg.push((id, tmp.to_path_buf()));
        drop(reg);
        let me = Self::with(file, Dest::Path { tmp, id }, target.to_path_buf());
        // Replacing a file keeps its permission bits (as editors and `sed -i` do).
        if let Ok(meta) = std::fs::metadata(target) {
            if meta.is_file() {
                me.early()?
                    .file
                    .set_permissions(meta.permissions())
                    .map_err(|e| Error::io(target, e))?;
            }
        }
        Ok(me)
    }

    fn with(file: File, dest: Dest, target: PathBuf) -> Self {
        let early = matches!(dest, Dest::Path { .. });
        AtomicFile {
            out: Some(BufWriter::with_capacity(BUFFER, Early::new(file, early))),
            dest: Some(dest),
            target,
            sink_error: Arc::new(Mutex::new(None)),
            sinks: Arc::new(()),
        }
    }

    fn early(&self) -> Result<&Early> {
        match &self.out {
            Some(o) => Ok(o.get_ref()),
            None => Err(Error::usage(&self.target, "the file is already closed")),
        }
    }

    fn out(&mut self) -> std::io::Result<&mut BufWriter<Early>> {
        self.out
            .as_mut()
            .ok_or_else(|| std::io::Error::other("the file is already closed"))
    }

    /// The temporary file's path (`None` for standard output), for a program that writes
    /// the file itself (ffmpeg): nothing may be written through this `AtomicFile` then.
    pub fn temp_path(&self) -> Option<&Path> {
        match &self.dest {
            Some(Dest::Path { tmp, .. }) => Some(tmp),
            _ => None,
        }
    }

    /// The final path ([`STDOUT_NAME`] for standard output).
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Seeks the underlying file (after flushing the buffer), for formats that write rows
    /// out of order (PFM stores the bottom row first).
    pub fn seek(&mut self, pos: SeekFrom) -> Result<u64> {
        let target = self.target.clone();
        self.out()
            .and_then(|o| o.seek(pos))
            .map_err(|e| Error::io(&target, e))
    }

    /// Flushes, syncs and renames the temporary file onto the target (or copies it to
    /// standard output). Every error (a full disk in the last buffer included) fails the
    /// commit, and the temporary file is then removed.
    pub fn commit(mut self) -> Result<()> {
        let target = self.target.clone();
        let io = |e| Error::io(&target, e);
        if Arc::strong_count(&self.sinks) != 1 {
            return Err(Error::usage(&target, "a writer of the file is still open"));
        }
        if let Some(e) = self
            .sink_error
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take()
        {
            return Err(io(e));
        }
        let out = self
            .out
            .take()
            .ok_or_else(|| Error::usage(&target, "already committed"))?;
        let mut early = out.into_inner().map_err(|e| io(e.into_error()))?;
        early.wait().map_err(io)?;
        let mut file = &early.file;
        match self.dest.take() {
            Some(Dest::Path { tmp, id }) => {
                let synced = file.sync_all();
                drop(early);
                let mut reg = live();
                // On any error the temporary is removed (TempPath's drop) under the lock.
                let persisted = synced
                    .map_err(io)
                    .and_then(|()| tmp.persist(&target).map_err(|e| io(e.error)));
                reg.retain(|(i, _)| *i != id);
                drop(reg);
                persisted?;
                sync_parent(&target);
                Ok(())
            }
            Some(Dest::Stdout) => {
                file.seek(SeekFrom::Start(0)).map_err(io)?;
                let stdout = std::io::stdout();
                let mut lock = stdout.lock();
                std::io::copy(&mut file, &mut lock).map_err(io)?;
                lock.flush().map_err(io)
            }
            None => Err(Error::usage(&target, "already committed")),
        }
    }

    /// A second, owned writer on the temporary file, for encoders that must own their
    /// writer and drop it without returning it (the `png` crate's stream writer). Write
    /// through only one of the two; drop the [`Sink`] before [`AtomicFile::commit`], which
    /// reports the sink's errors, those of its last flush on drop included.
    pub fn sink(&self) -> Result<Sink> {
        let own = self.early()?;
        let file = own
            .file
            .try_clone()
            .map_err(|e| Error::io(&self.target, e))?;
        Ok(Sink {
            // Synced early exactly when this file is.
            out: Some(BufWriter::with_capacity(
                BUFFER,
                Early::new(file, own.enabled),
            )),
            error: Arc::clone(&self.sink_error),
            _alive: Arc::clone(&self.sinks),
        })
    }

    /// [`AtomicFile::commit`] once all `height` rows are written; otherwise an error, and the
    /// temporary file is removed (the shared `finish` of the row writers).
    pub fn commit_rows(self, rows: usize, height: usize) -> Result<()> {
        if rows != height {
            return Err(Error::usage(
                &self.target,
                format!("only {rows} of {height} rows were written; no file was made"),
            ));
        }
        self.commit()
    }

    /// Writes all of `buf`, naming the target on failure.
    pub fn write_all_named(&mut self, buf: &[u8]) -> Result<()> {
        let target = self.target.clone();
        self.out()
            .and_then(|o| o.write_all(buf))
            .map_err(|e| Error::io(&target, e))
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        // Close before removing (Windows cannot remove an open file); the buffer's last
        // flush starts no sync of a file about to be removed.
        if let Some(out) = self.out.as_mut() {
            out.get_mut().enabled = false;
        }
        drop(self.out.take());
        if let Some(Dest::Path { tmp, id }) = self.dest.take() {
            let mut reg = live();
            drop(tmp);
            reg.retain(|(i, _)| *i != id);
        }
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.out()?.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.out()?.flush()
    }
}

/// An owned, buffered writer on an [`AtomicFile`]'s temporary (see [`AtomicFile::sink`]):
/// its first error, including one of the flush on drop, is kept for the commit to report.
#[derive(Debug)]
pub struct Sink {
    out: Option<BufWriter<Early>>,
    error: ErrorSlot,
    _alive: Arc<()>,
}

impl Sink {
    fn keep(&self, e: std::io::Error) -> std::io::Error {
        let copy = std::io::Error::new(e.kind(), e.to_string());
        let mut slot = self.error.lock().unwrap_or_else(PoisonError::into_inner);
        if slot.is_none() {
            *slot = Some(e);
        }
        copy
    }
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let r = match self.out.as_mut() {
            Some(o) => o.write(buf),
            None => return Err(std::io::Error::other("the sink is closed")),
        };
        r.map_err(|e| self.keep(e))
    }
    fn flush(&mut self) -> std::io::Result<()> {
        let r = match self.out.as_mut() {
            Some(o) => o.flush(),
            None => return Ok(()),
        };
        r.map_err(|e| self.keep(e))
    }
}

impl Drop for Sink {
    fn drop(&mut self) {
        if let Some(out) = self.out.take() {
            match out.into_inner() {
                Ok(mut early) => {
                    if let Err(e) = early.wait() {
                        self.keep(e);
                    }
                }
                Err(e) => {
                    self.keep(e.into_error());
                }
            }
        }
    }
}

/// The `NAME` part of a temporary's name: the target's name cut (at a character boundary)
/// so that the whole temporary name fits in [`NAME_MAX`] bytes.
fn temp_stem(target: &Path) -> String {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // ".NAME." + PID (≤ 10 digits) + "." + random + suffix.
    let room = NAME_MAX - (2 + 10 + 1 + RAND_CHARS + TEMP_SUFFIX.len());
    let mut end = name.len().min(room);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    name[..end].to_string()
}

/// Removes this target's temporaries in `dir` left by processes that no longer exist (a
/// `SIGKILL`, a power cut). Only names of exactly our pattern, only dead owners; where the
/// system cannot tell whether a process lives (no `/proc`), nothing is removed.
fn remove_stale(dir: &Path, short: &str) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let prefix = format!(".{short}.");
    let me = std::process::id();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(pid) = stale_owner(name, &prefix) else {
            continue;
        };
        if pid != me && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// The owner's PID when `name` is `PREFIX` + `PID.XXXXXX.hdrtm-tmp`.
fn stale_owner(name: &str, prefix: &str) -> Option<u32> {
    let rest = name.strip_prefix(prefix)?.strip_suffix(TEMP_SUFFIX)?;
    let (pid, rand) = rest.split_once('.')?;
    let ok = rand.len() == RAND_CHARS
        && rand.bytes().all(|b| b.is_ascii_alphanumeric())
        && !pid.is_empty()
        && pid.bytes().all(|b| b.is_ascii_digit());
    ok.then(|| pid.parse().ok()).flatten()
}

/// Creates `.SHORT.PID.XXXXXX.hdrtm-tmp` in `dir`, mode `0666 & ~umask`. By hand rather
/// than with `tempfile::Builder`, whose errors name the temporary's path: the user knows
/// only the target, which [`Error::Io`] names, and gets the operating system's error alone.
fn create_temp(dir: &Path, short: &str) -> std::io::Result<(File, TempPath)> {
    const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789";
    let pid = std::process::id();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let mut state = u64::from(nanos) ^ (u64::from(pid) << 32) ^ NEXT_ID.load(Ordering::Relaxed);
    for _ in 0..100 {
        let mut rand = String::with_capacity(RAND_CHARS);
        for _ in 0..RAND_CHARS {
            // SplitMix64: uniqueness, not secrecy (create_new refuses an existing name).
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^= z >> 31;
            rand.push(ALPHABET[(z % ALPHABET.len() as u64) as usize] as char);
        }
        let path = dir.join(format!(".{short}.{pid}.{rand}{TEMP_SUFFIX}"));
        let mut options = std::fs::OpenOptions::new();
        options.read(true).write(true).create_new(true);
        #[cfg(unix)]
        {
            use std::os::unix::fs::OpenOptionsExt;
            // open(2) applies the umask to this mode.
            options.mode(0o666);
        }
        match options.open(&path) {
            Ok(file) => {
                return match TempPath::try_from_path(&path) {
                    Ok(tmp) => Ok((file, tmp)),
                    Err(e) => {
                        let _ = std::fs::remove_file(&path);
                        Err(e)
                    }
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    Err(std::io::Error::new(
        std::io::ErrorKind::AlreadyExists,
        "no free temporary file name",
    ))
}

/// Makes the rename durable. Best effort: some file systems refuse to sync a directory
/// (EINVAL), and the data itself is already synced.
fn sync_parent(target: &Path) {
    let dir = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Opens `path` for reading, naming it on failure.
pub(crate) fn open_file(path: &Path) -> Result<File> {
    File::open(path).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn commit_renames_and_drop_removes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.bin");
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all_named(b"hello").unwrap();
        assert_eq!(names(dir.path()).len(), 1);
        assert!(!p.exists());
        f.commit().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"hello");
        let f = AtomicFile::create(&p).unwrap();
        drop(f);
        assert_eq!(names(dir.path()), vec!["a.bin"]);
    }

    #[test]
    fn temporaries_are_registered_until_committed_or_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let f = AtomicFile::create(&dir.path().join("x.png")).unwrap();
        let path = live()
            .iter()
            .map(|(_, p)| p.clone())
            .find(|p| p.starts_with(dir.path()))
            .expect("registered");
        assert!(path.exists());
        drop(f);
        assert!(!live().iter().any(|(_, p)| p == &path));
    }

    #[test]
    fn long_names_fit() {
        let dir = tempfile::tempdir().unwrap();
        // 250 bytes with a 2-byte character across the cut.
        let name = format!("{}é{}.png", "a".repeat(220), "b".repeat(24));
        assert_eq!(name.len(), 250);
        let p = dir.path().join(&name);
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all_named(b"x").unwrap();
        f.commit().unwrap();
        assert!(p.exists());
        let stem = temp_stem(&p);
        assert!(stem.len() <= 226 && name.starts_with(&stem));
    }

    #[test]
    fn stale_names_are_parsed_strictly() {
        assert_eq!(
            stale_owner(".a.png.123.aB3xZ9.hdrtm-tmp", ".a.png."),
            Some(123)
        );
        assert_eq!(stale_owner(".a.png.123.aB3xZ.hdrtm-tmp", ".a.png."), None);
        assert_eq!(stale_owner(".a.png.x1.aB3xZ9.hdrtm-tmp", ".a.png."), None);
        // Another target's temporary whose name extends this one's.
        assert_eq!(
            stale_owner(".a.png.7.123.aB3xZ9.hdrtm-tmp", ".a.png."),
            None
        );
        assert_eq!(stale_owner(".a.png.123.aB3xZ9.tmp", ".a.png."), None);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn stale_temporaries_of_dead_processes_only_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("o.png");
        // A PID above the kernel's maximum (4194304) never runs; our own PID's parent does.
        let dead = dir.path().join(".o.png.4999999.abcdef.hdrtm-tmp");
        let alive = dir.path().join(format!(
            ".o.png.{}.abcdef.hdrtm-tmp",
            std::os::unix::process::parent_id()
        ));
        let other = dir.path().join(".other.png.4999999.abcdef.hdrtm-tmp");
        for f in [&dead, &alive, &other] {
            std::fs::write(f, b"x").unwrap();
        }
        let f = AtomicFile::create(&p).unwrap();
        drop(f);
        assert!(!dead.exists(), "a dead owner's temporary is removed");
        assert!(alive.exists(), "a live owner's temporary is kept");
        assert!(other.exists(), "another target's temporary is kept");
    }

    #[cfg(unix)]
    #[test]
    fn modes_follow_the_umask_and_replacements_keep_theirs() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        // The umask cannot be read without changing it: compare with a file made by std.
        let probe = dir.path().join("probe");
        std::fs::write(&probe, b"").unwrap();
        let want = std::fs::metadata(&probe).unwrap().permissions().mode() & 0o777;
        let p = dir.path().join("n.png");
        let f = AtomicFile::create(&p).unwrap();
        f.commit().unwrap();
        assert_eq!(
            std::fs::metadata(&p).unwrap().permissions().mode() & 0o777,
            want
        );
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o640)).unwrap();
        let f = AtomicFile::create(&p).unwrap();
        f.commit().unwrap();
        assert_eq!(
            std::fs::metadata(&p).unwrap().permissions().mode() & 0o777,
            0o640
        );
    }

    #[test]
    fn sink_errors_fail_the_commit() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.png");
        let f = AtomicFile::create(&p).unwrap();
        let sink = f.sink().unwrap();
        *f.sink_error.lock().unwrap() = Some(std::io::Error::other("disk on fire"));
        drop(sink);
        let e = f.commit().unwrap_err().to_string();
        assert!(e.contains("disk on fire") && e.contains("s.png"), "{e}");
        assert!(!p.exists());
        assert!(names(dir.path()).is_empty(), "no temporary left");
        let f = AtomicFile::create(&p).unwrap();
        let sink = f.sink().unwrap();
        assert!(f.commit().unwrap_err().to_string().contains("still open"));
        drop(sink);
    }

    /// Pseudo-random bytes, so that a misplaced buffer shows.
    fn noise(n: usize) -> Vec<u8> {
        crate::png_strips::tests::noise(0x9E37_79B9_7F4A_7C15, n)
    }

    #[test]
    fn large_outputs_are_synced_early_and_come_out_whole() {
        let dir = tempfile::tempdir().unwrap();
        // Three and a bit writeback intervals, in pieces that do not divide them.
        let data = noise(3 * WRITEBACK as usize + 12_345);
        let p = dir.path().join("big.bin");
        let mut f = AtomicFile::create(&p).unwrap();
        for piece in data.chunks(777_777) {
            f.write_all_named(piece).unwrap();
        }
        let started = f.out.as_ref().unwrap().get_ref().started;
        assert!(started >= 1, "synced in the background while written");
        f.commit().unwrap();
        assert!(std::fs::read(&p).unwrap() == data, "the file as written");
        // Through a sink, as the PNG writer writes.
        let q = dir.path().join("sunk.bin");
        let f = AtomicFile::create(&q).unwrap();
        let mut sink = f.sink().unwrap();
        for piece in data.chunks(65_537) {
            sink.write_all(piece).unwrap();
        }
        let started = sink.out.as_ref().unwrap().get_ref().started;
        assert!(
            started >= 1,
            "the sink synced in the background while written"
        );
        drop(sink);
        f.commit().unwrap();
        assert!(
            std::fs::read(&q).unwrap() == data,
            "the sunk file as written"
        );
        assert_eq!(names(dir.path()), vec!["big.bin", "sunk.bin"]);
        // Standard output's anonymous temporary is never synced.
        let f = AtomicFile::create(Path::new("-")).unwrap();
        assert!(!f.out.as_ref().unwrap().get_ref().enabled);
        assert!(!f.sink().unwrap().out.as_ref().unwrap().get_ref().enabled);
    }

    /// An injected background sync that has failed (finished, so that the next write due
    /// for a sync collects it).
    fn failed_sync() -> Option<std::thread::JoinHandle<std::io::Result<()>>> {
        let h = std::thread::spawn(|| -> std::io::Result<()> {
            Err(std::io::Error::other("the disk went away"))
        });
        while !h.is_finished() {
            std::thread::yield_now();
        }
        Some(h)
    }

    #[test]
    fn a_failed_background_sync_fails_the_commit() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.png");
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all_named(b"data").unwrap();
        f.out.as_mut().unwrap().get_mut().sync = failed_sync();
        let e = f.commit().unwrap_err().to_string();
        assert!(
            e.contains("the disk went away") && e.contains("f.png"),
            "{e}"
        );
        assert!(names(dir.path()).is_empty(), "no file, no temporary");
        // The same through a sink: its drop keeps the error for the commit.
        let f = AtomicFile::create(&p).unwrap();
        let mut sink = f.sink().unwrap();
        sink.write_all(b"data").unwrap();
        sink.out.as_mut().unwrap().get_mut().sync = failed_sync();
        drop(sink);
        let e = f.commit().unwrap_err().to_string();
        assert!(e.contains("the disk went away"), "{e}");
        assert!(names(dir.path()).is_empty(), "no file, no temporary");
        // One collected when the next is due fails every write after it, not the one that
        // went through, and the commit.
        let mut f = AtomicFile::create(&p).unwrap();
        f.out.as_mut().unwrap().get_mut().sync = failed_sync();
        let due = noise(WRITEBACK as usize + (1 << 20));
        assert!(
            f.write_all_named(&due).is_ok(),
            "written before the error was known"
        );
        for _ in 0..2 {
            let e = f.write_all_named(&due).unwrap_err().to_string();
            assert!(e.contains("the disk went away"), "{e}");
        }
        assert!(f
            .commit()
            .unwrap_err()
            .to_string()
            .contains("the disk went away"));
        assert!(names(dir.path()).is_empty(), "no file, no temporary");
    }
}
