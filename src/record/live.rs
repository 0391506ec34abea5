//! Reading a recording while it is being written (`tgm replay --follow`).
//!
//! A file still being written has no summary and no chunk index, and a read that finds no more
//! bytes may only mean that the writer has not written them yet. [`LiveFile`] reads such a file:
//! at its end it waits for it to grow, and reports the end only once the file has not grown for
//! the idle timeout, or once the writer is known to be gone (a stream on stdin that closed). So a
//! record cut by the end of what has been written so far is waited for, never taken for damage
//! while the writer may still finish it; only once the file has stopped growing is a cut record
//! what it is in a batch, `truncated`. A stream on stdin is spooled to a temporary file
//! ([`StdinSpool`]) and followed like one, so both are read by the same framing as every file.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How often a follower looks for new bytes at the end of the file: a tenth of a 100 ms frame,
/// so that polling adds little to a decision's latency, and costs nothing measurable.
const POLL: Duration = Duration::from_millis(10);

/// How a recording is followed.
#[derive(Debug, Clone)]
pub struct Follow {
    /// Wall-clock time without growth after which the file counts as finished.
    pub idle: Duration,
    /// Log time (ns) a stream may fall behind the newest message and still be waited for by the
    /// reorder buffer (`order::Watermark::streams`).
    pub stream_idle_ns: u64,
    /// Set once the writer is gone (the stdin spool's end): the end of the file is then final
    /// at once.
    pub closed: Option<Arc<AtomicBool>>,
}

/// Waits for a file that its writer has not created yet, as long as the idle timeout.
pub fn wait_for_file(path: &Path, follow: &Follow) -> std::io::Result<()> {
    let started = Instant::now();
    loop {
        match std::fs::metadata(path) {
            Err(error)
                if error.kind() == std::io::ErrorKind::NotFound
                    && started.elapsed() < follow.idle =>
            {
                std::thread::sleep(POLL)
            }
            other => return other.map(drop),
        }
    }
}

/// A file that may still grow, read through to the end its writer gives it.
pub struct LiveFile {
    file: File,
    path: PathBuf,
    idle: Duration,
    closed: Option<Arc<AtomicBool>>,
}

impl LiveFile {
    pub fn open(path: &Path, follow: &Follow) -> std::io::Result<LiveFile> {
        Ok(LiveFile {
            file: File::open(path)?,
            path: path.to_path_buf(),
            idle: follow.idle,
            closed: follow.closed.clone(),
        })
    }

    /// At the end of what has been read: an error if the file is no longer one that grows from
    /// there. A writer that truncates it and writes anew, or another file renamed over it, would
    /// otherwise be read on from the old offset in other bytes (reported as damage that is not
    /// in either), or waited for at an end that has moved.
    fn check_still_growing(&mut self) -> std::io::Result<()> {
        use std::os::unix::fs::MetadataExt;
        let read_to = self.file.stream_position()?;
        let held = self.file.metadata()?;
        if held.len() < read_to {
            return Err(std::io::Error::other(format!(
                "{} shrank from {read_to} to {} bytes while it was followed: truncated or \
                 rewritten, so what it holds now is not the recording read so far",
                self.path.display(),
                held.len()
            )));
        }
        if let Ok(named) = std::fs::metadata(&self.path) {
            if (named.dev(), named.ino()) != (held.dev(), held.ino()) {
                return Err(std::io::Error::other(format!(
                    "{} was replaced by another file while it was followed (renamed over it); \
                     the replay read the first to its end",
                    self.path.display()
                )));
            }
        }
        Ok(())
    }

    fn writer_gone(&self) -> bool {
        self.closed
            .as_ref()
            .is_some_and(|closed| closed.load(Ordering::Acquire))
    }
}

impl Read for LiveFile {
    /// Waits at the end of the file for more bytes; `Ok(0)` once it has not grown for the idle
    /// timeout, or its writer is gone and nothing more came.
    fn read(&mut self, buffer: &mut [u8]) -> std::io::Result<usize> {
        let quiet_since = Instant::now();
        loop {
            // Checked before the read: bytes written just before the writer went are still read.
            let gone = self.writer_gone();
            let read = self.file.read(buffer)?;
            if read > 0 || buffer.is_empty() {
                return Ok(read);
            }
            self.check_still_growing()?;
            if gone || quiet_since.elapsed() >= self.idle {
                return Ok(read);
            }
            std::thread::sleep(POLL);
        }
    }
}

impl Seek for LiveFile {
    fn seek(&mut self, position: SeekFrom) -> std::io::Result<u64> {
        self.file.seek(position)
    }
}

/// Standard input copied to a temporary file as it comes, so that it can be followed like a
/// growing file (and read again from its start, as finding the session facts first needs). The
/// file is removed when the spool is dropped, and also when the process is stopped by a signal
/// (Ctrl-C, `kill`, a reader of stdout gone), since a live stream is ended that way at least as
/// often as by its end: the spool of a long stream would otherwise be left in the temporary
/// folder, as large as the stream. Spools left by a process killed outright (SIGKILL) are
/// removed by the next one.
pub struct StdinSpool {
    path: PathBuf,
    closed: Arc<AtomicBool>,
}

impl StdinSpool {
    /// Starts copying stdin in a thread of its own.
    pub fn start() -> std::io::Result<StdinSpool> {
        remove_spools_of_dead_processes();
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |since| since.as_nanos());
        let path = std::env::temp_dir().join(format!(
            "{SPOOL_PREFIX}{}-{nanos}.mcap",
            crate::process::writer_tag()
        ));
        let mut spool = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)?;
        crate::process::hold(&spool)?;
        remove_on_signals(&path);
        let closed = Arc::new(AtomicBool::new(false));
        let done = Arc::clone(&closed);
        std::thread::spawn(move || {
            let mut stdin = std::io::stdin().lock();
            let mut buffer = vec![0u8; 64 * 1024];
            loop {
                match stdin.read(&mut buffer) {
                    Ok(0) => break,
                    Ok(read) => {
                        if let Err(error) = spool.write_all(&buffer[..read]) {
                            tracing::error!("copying stdin to the spool file: {error}");
                            break;
                        }
                    }
                    Err(error) if error.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(error) => {
                        tracing::error!("reading stdin: {error}");
                        break;
                    }
                }
            }
            done.store(true, Ordering::Release);
        });
        Ok(StdinSpool { path, closed })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Set once stdin has ended.
    pub fn closed(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.closed)
    }
}

impl Drop for StdinSpool {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

const SPOOL_PREFIX: &str = "tgm-replay-stdin-";

/// The spool to remove if a signal stops the process: a C string leaked for the handler, which
/// may only make async-signal-safe calls.
static SPOOL_TO_REMOVE: std::sync::atomic::AtomicPtr<libc::c_char> =
    std::sync::atomic::AtomicPtr::new(std::ptr::null_mut());

/// On SIGINT, SIGTERM, SIGHUP and SIGPIPE: remove the spool, then die of the signal as before
/// (its default action, so the exit status still tells which).
fn remove_on_signals(path: &Path) {
    use std::os::unix::ffi::OsStrExt;
    let Ok(text) = std::ffi::CString::new(path.as_os_str().as_bytes()) else {
        return;
    };
    SPOOL_TO_REMOVE.store(text.into_raw(), Ordering::Release);
    extern "C" fn on_signal(signal: libc::c_int) {
        let path = SPOOL_TO_REMOVE.load(Ordering::Acquire);
        // SAFETY: unlink, signal and raise are async-signal-safe; `path` is a leaked C string
        // that is never freed.
        unsafe {
            if !path.is_null() {
                libc::unlink(path);
            }
            libc::signal(signal, libc::SIG_DFL);
            libc::raise(signal);
        }
    }
    for signal in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP, libc::SIGPIPE] {
        // SAFETY: installs a handler that makes only async-signal-safe calls, and puts back a
        // signal the process was started to ignore (`nohup`, a background job's SIGINT): it
        // must go on ignoring it.
        unsafe {
            let previous = libc::signal(signal, on_signal as *const () as libc::sighandler_t);
            if previous == libc::SIG_IGN {
                libc::signal(signal, libc::SIG_IGN);
            }
        }
    }
}

/// Removes the spools whose process is gone (killed outright, so its handler never ran). A
/// spool's name holds its host and process id; one whose process lives, or of another host (a
/// temporary folder on shared storage), is another replay's.
fn remove_spools_of_dead_processes() {
    crate::process::remove_files_killed_writers_left(
        &std::env::temp_dir(),
        |name| {
            let rest = name.strip_prefix(SPOOL_PREFIX)?.strip_suffix(".mcap")?;
            rest.rsplit_once('-').map(|(tag, _nanos)| tag)
        },
        "the stdin spool of a replay",
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_read_at_the_end_waits_for_the_writer_then_gives_up_after_the_idle_timeout() {
        let dir = std::env::temp_dir().join(format!("tgm-live-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("growing.mcap");
        std::fs::write(&path, b"ab").unwrap();
        let follow = Follow {
            idle: Duration::from_millis(300),
            stream_idle_ns: 0,
            closed: None,
        };
        let mut live = LiveFile::open(&path, &follow).unwrap();
        let writer_path = path.clone();
        let writer = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(100));
            let mut file = std::fs::OpenOptions::new()
                .append(true)
                .open(writer_path)
                .unwrap();
            file.write_all(b"cd").unwrap();
        });
        let mut buffer = [0u8; 8];
        assert_eq!(live.read(&mut buffer).unwrap(), 2);
        // The end of the first two bytes is not the end: the read waits for the next two.
        assert_eq!(live.read(&mut buffer).unwrap(), 2);
        assert_eq!(&buffer[..2], b"cd");
        writer.join().unwrap();
        let started = Instant::now();
        assert_eq!(live.read(&mut buffer).unwrap(), 0);
        assert!(started.elapsed() >= Duration::from_millis(300));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A followed file truncated (and written anew) or replaced by a rename is an error at the
    /// end of what was read, not more bytes of the same recording.
    #[test]
    fn a_file_that_shrinks_or_is_replaced_is_an_error_not_more_of_it() {
        let dir = std::env::temp_dir().join(format!("tgm-live-shrink-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("followed.mcap");
        let follow = Follow {
            idle: Duration::from_secs(5),
            stream_idle_ns: 0,
            closed: None,
        };
        let mut buffer = [0u8; 8];
        std::fs::write(&path, b"abcd").unwrap();
        let mut live = LiveFile::open(&path, &follow).unwrap();
        assert_eq!(live.read(&mut buffer).unwrap(), 4);
        std::fs::write(&path, b"xy").unwrap();
        let error = live.read(&mut buffer).unwrap_err().to_string();
        assert!(error.contains("shrank from 4 to 2 bytes"), "{error}");

        std::fs::write(&path, b"abcd").unwrap();
        let mut live = LiveFile::open(&path, &follow).unwrap();
        assert_eq!(live.read(&mut buffer).unwrap(), 4);
        let other = dir.join("other.mcap");
        std::fs::write(&other, b"abcdefgh").unwrap();
        std::fs::rename(&other, &path).unwrap();
        let error = live.read(&mut buffer).unwrap_err().to_string();
        assert!(error.contains("was replaced by another file"), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
