//! This machine and its processes, for files named after their writer: a temporary file whose
//! process is gone was left by a kill and may be removed, one whose process runs is that run's,
//! and one of another machine (on shared storage, where a process id says nothing) is left alone.

/// This machine's name, as lock files and upload markers give it.
pub fn host_name() -> String {
    let mut buffer = [0u8; 256];
    // SAFETY: the buffer is valid for its whole length, which is what gethostname may write.
    if unsafe { libc::gethostname(buffer.as_mut_ptr().cast(), buffer.len()) } != 0 {
        return "unknown".to_string();
    }
    let end = buffer.iter().position(|&b| b == 0).unwrap_or(buffer.len());
    String::from_utf8_lossy(&buffer[..end]).into_owned()
}

/// This machine's name as it may stand in a file name.
fn host_in_file_name() -> String {
    host_name().replace(['/', '\\'], "_")
}

/// `HOST-PID` of this process, for the name of a file it writes.
pub fn writer_tag() -> String {
    format!("{}-{}", host_in_file_name(), std::process::id())
}

/// Whether the writer a [`writer_tag`] names was a process of this machine that is gone.
fn writer_is_gone(tag: &str) -> bool {
    let Some((host, pid)) = tag.rsplit_once('-') else {
        return false;
    };
    host == host_in_file_name() && pid.parse().is_ok_and(is_gone)
}

/// Removes the files of `folder` that killed writers left: those whose name `tag_of` reads a
/// [`writer_tag`] from, of this host, whose process is gone and whose lock is free (one of
/// another host, on shared storage, may be writing still; its lock says so even where its name
/// does not). `what` names such a file in the notice.
pub fn remove_files_killed_writers_left(
    folder: &std::path::Path,
    tag_of: impl Fn(&str) -> Option<&str>,
    what: &str,
) {
    let Ok(entries) = std::fs::read_dir(folder) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        if tag_of(&name).is_some_and(writer_is_gone)
            && entry.file_type().is_ok_and(|kind| kind.is_file())
            && !is_held(&path)
        {
            tracing::info!("removing {}, {what} that was killed", path.display());
            let _ = std::fs::remove_file(&path);
        }
    }
}

/// Takes the advisory lock (`flock`) of a file this process writes, held until the file is
/// closed: a file a live writer holds is never taken for one a killed run left, even by a
/// machine of the same name, or a container that sees other process ids ([`is_held`]).
pub fn hold(file: &std::fs::File) -> std::io::Result<()> {
    use std::os::unix::io::AsRawFd;
    // SAFETY: flock on a descriptor the caller owns; it reads and writes no memory.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Whether the file at `path` is held by its writer ([`hold`]); when that cannot be told (it
/// cannot be opened), it counts as held.
pub fn is_held(path: &std::path::Path) -> bool {
    std::fs::File::open(path).map_or(true, |file| hold(&file).is_err())
}

/// Whether no process has the id `pid` (on this machine).
pub fn is_gone(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: kill with signal 0 sends nothing; it only checks whether the process exists.
    let refused = unsafe { libc::kill(pid, 0) } != 0;
    refused && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_process_runs_and_a_finished_child_is_gone() {
        assert!(!is_gone(std::process::id()));
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        child.wait().unwrap();
        assert!(is_gone(pid));
    }
}
