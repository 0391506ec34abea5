//! A recording in a local file, handed to the reader as object storage's are
//! ([`RecordingBytes`]), so that its hash comes from the bytes the replay reads
//! ([`super::prefix_hash`]) and the file is read once, not once for the replay and once more
//! for the manifest.

use super::prefix_hash::PrefixHash;
use crate::record::reader::{require_regular_file, ReadSeek, RecordingBytes};
use anyhow::{Context, Result};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Reads of what the replays left unread, when the hash is finished: as large as the framing's,
/// which is what BLAKE3's wide kernels want.
const READ_SIZE: usize = 64 * 1024;

/// A regular file to read as a recording; its readers share its hash.
#[derive(Debug)]
pub struct LocalFile {
    path: PathBuf,
    size: u64,
    hash: Arc<PrefixHash>,
}

impl LocalFile {
    /// Refuses anything but a regular file ([`require_regular_file`]), before reading it.
    pub fn open(path: &Path) -> std::io::Result<LocalFile> {
        require_regular_file(path)?;
        Ok(LocalFile {
            path: path.to_path_buf(),
            size: std::fs::metadata(path)?.len(),
            hash: Arc::default(),
        })
    }

    /// The size and BLAKE3 of the whole file: from the bytes read so far from its start on (by
    /// any reader of it), and what those did not cover, read now up to the file's end.
    pub fn hash(&self) -> Result<(u64, String)> {
        let reading = || -> std::io::Result<()> {
            let mut file = File::open(&self.path)?;
            let mut offset = file.seek(SeekFrom::Start(self.hash.up_to()))?;
            let mut buffer = vec![0u8; READ_SIZE];
            loop {
                let read = match file.read(&mut buffer) {
                    Ok(0) => return Ok(()),
                    Ok(read) => read,
                    Err(error) if error.kind() == std::io::ErrorKind::Interrupted => continue,
                    Err(error) => return Err(error),
                };
                self.hash.feed(offset, &buffer[..read]);
                offset += read as u64;
            }
        };
        reading().with_context(|| format!("reading {}", self.path.display()))?;
        Ok(self.hash.finish())
    }
}

impl RecordingBytes for LocalFile {
    fn size(&self) -> u64 {
        self.size
    }

    fn open(&self) -> std::io::Result<Box<dyn ReadSeek>> {
        Ok(Box::new(HashingFile {
            file: File::open(&self.path)?,
            position: 0,
            hash: Arc::clone(&self.hash),
        }))
    }
}

/// A file whose reads feed the hash of the [`LocalFile`] it was opened from.
struct HashingFile {
    file: File,
    position: u64,
    hash: Arc<PrefixHash>,
}

impl Read for HashingFile {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        let read = self.file.read(out)?;
        self.hash.feed(self.position, &out[..read]);
        self.position += read as u64;
        Ok(read)
    }
}

impl Seek for HashingFile {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.position = self.file.seek(to)?;
        Ok(self.position)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blake3_hex(bytes: &[u8]) -> String {
        blake3::hash(bytes).to_hex().to_string()
    }

    #[test]
    fn the_hash_is_the_whole_files_whatever_the_readers_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("recording.mcap");
        let content: Vec<u8> = (0..200_000u32).map(|i| (i * 7 % 251) as u8).collect();
        std::fs::write(&path, &content).unwrap();
        let local = LocalFile::open(&path).unwrap();
        assert_eq!(local.size(), content.len() as u64);
        // As opening reads: the magic, then the footer, seeked to.
        let mut reader = local.open().unwrap();
        let mut magic = [0u8; 8];
        reader.read_exact(&mut magic).unwrap();
        reader.seek(SeekFrom::End(-100)).unwrap();
        reader.read_exact(&mut [0u8; 100]).unwrap();
        // A second reader, as the replay: from the start, stopping short of the end.
        let mut replay = local.open().unwrap();
        let mut first = vec![0u8; 150_000];
        replay.read_exact(&mut first).unwrap();
        assert_eq!(local.hash.up_to(), 150_000);
        assert_eq!(
            local.hash().unwrap(),
            (content.len() as u64, blake3_hex(&content))
        );
    }

    #[test]
    fn a_file_never_read_is_hashed_whole() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.mcap");
        std::fs::write(&path, b"").unwrap();
        let local = LocalFile::open(&path).unwrap();
        assert_eq!(local.hash().unwrap(), (0, blake3_hex(b"")));
    }

    #[test]
    fn a_folder_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let error = LocalFile::open(dir.path()).unwrap_err();
        assert!(error.to_string().contains("a folder"), "{error}");
    }
}
