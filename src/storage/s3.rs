//! The S3 client (object_store's), run to completion on a current-thread tokio runtime for the
//! blocking code around it: listing, range reads through [`ObjectReader`], uploads and deletes.
//!
//! Credentials and settings come from the standard environment variables (object_store's
//! `AmazonS3Builder::from_env`: `AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`,
//! `AWS_SESSION_TOKEN`, `AWS_REGION`, `AWS_ENDPOINT_URL` or `AWS_ENDPOINT`, `AWS_ALLOW_HTTP`, …),
//! then from the shared files for what the environment leaves out ([`super::credentials`]).
//! Every error is reported naming the object's `s3://` URL, with credentials masked
//! ([`super::mask`]).
//!
//! Every request is retried by object_store on a server error (5xx), 429, 408 or a connection
//! that failed or broke, up to [`MAX_RETRIES`] times within [`RETRY_TIMEOUT`]: the first retry
//! after 200 ms, each next one after a random time between 200 ms and three times the last wait,
//! at most 5 s (AWS's "decorrelated jitter"): about 7 s in all on average, 18 s at most.

use super::credentials;
use super::prefix_hash::PrefixHash;
use super::{mask, ObjectUrl};
use crate::record::reader::{ReadSeek, RecordingBytes};
use anyhow::{anyhow, bail, Context, Result};
use object_store::aws::{AmazonS3, AmazonS3Builder};
use object_store::path::Path as ObjectPath;
use object_store::{BackoffConfig, ObjectStore, ObjectStoreExt, PutPayload, RetryConfig};
use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock, PoisonError};
use std::time::Duration;

/// The most bytes one range request reads ahead: the reader's small reads (framing reads 64 KiB
/// at a time) are served from it, so a recording read in order costs one request per 8 MiB, and
/// a reader holds at most this much besides the record it asked for.
pub const READ_AHEAD: usize = 8 << 20;

/// The read-ahead after a seek, doubled by every read that goes on where the last one ended:
/// opening a recording reads its magic, its footer and its summary from three places, which
/// should not cost 8 MiB each.
pub const FIRST_READ_AHEAD: usize = 64 << 10;

/// Files up to this size are uploaded with one PUT; larger ones in parts of this size (S3 wants
/// at least 5 MiB per part but the last), so an upload holds at most one part in memory.
pub const PART_SIZE: usize = 8 << 20;

/// Retries of one request, and the time after which a failing request is not retried again.
pub const MAX_RETRIES: usize = 6;
pub const RETRY_TIMEOUT: Duration = Duration::from_secs(60);

/// The largest JSON object (a manifest or part.json) read whole into memory.
const MAX_JSON_BYTES: u64 = 64 << 20;

fn retry_config() -> RetryConfig {
    RetryConfig {
        backoff: BackoffConfig {
            init_backoff: Duration::from_millis(200),
            max_backoff: Duration::from_secs(5),
            base: 3.0,
        },
        max_retries: MAX_RETRIES,
        retry_timeout: RETRY_TIMEOUT,
    }
}

/// Runs `future` to completion on the process's runtime (callable from any thread; tokio's
/// current-thread runtime lets several threads block on it at once).
fn block_on<F: std::future::Future>(future: F) -> Result<F::Output> {
    static RUNTIME: OnceLock<std::result::Result<tokio::runtime::Runtime, String>> =
        OnceLock::new();
    let runtime = RUNTIME.get_or_init(|| {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|error| error.to_string())
    });
    match runtime {
        Ok(runtime) => Ok(runtime.block_on(future)),
        Err(error) => bail!("starting the runtime for object storage: {error}"),
    }
}

/// One bucket's client.
pub struct Bucket {
    name: String,
    store: AmazonS3,
}

impl std::fmt::Debug for Bucket {
    // The client's settings stay out of any debug output.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Bucket({})", self.name)
    }
}

/// The client of `name` (made once per process).
fn bucket(name: &str) -> Result<Arc<Bucket>> {
    static BUCKETS: Mutex<BTreeMap<String, Arc<Bucket>>> = Mutex::new(BTreeMap::new());
    let mut buckets = BUCKETS.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(bucket) = buckets.get(name) {
        return Ok(Arc::clone(bucket));
    }
    let store = builder(name)?.build().map_err(|error| {
        anyhow!(
            "setting up the S3 client for s3://{name}/: {}",
            describe(&error)
        )
    })?;
    let bucket = Arc::new(Bucket {
        name: name.to_string(),
        store,
    });
    buckets.insert(name.to_string(), Arc::clone(&bucket));
    Ok(bucket)
}

fn is_set(variable: &str) -> bool {
    std::env::var_os(variable).is_some_and(|value| !value.is_empty())
}

fn builder(bucket: &str) -> Result<AmazonS3Builder> {
    let mut builder = AmazonS3Builder::from_env()
        .with_bucket_name(bucket)
        .with_retry(retry_config());
    let profile = credentials::profile()?;
    if !is_set("AWS_ACCESS_KEY_ID") {
        if let (Some(id), Some(secret)) = (profile.access_key_id, profile.secret_access_key) {
            remember_secret(&secret);
            builder = builder
                .with_access_key_id(id)
                .with_secret_access_key(secret);
            if let Some(token) = profile.session_token {
                remember_secret(&token);
                builder = builder.with_token(token);
            }
        }
    }
    if !is_set("AWS_REGION") && !is_set("AWS_DEFAULT_REGION") {
        if let Some(region) = profile.region {
            builder = builder.with_region(region);
        }
    }
    if !is_set("AWS_ENDPOINT_URL") && !is_set("AWS_ENDPOINT") {
        if let Some(endpoint) = profile.endpoint_url {
            builder = builder.with_endpoint(endpoint);
        }
    }
    Ok(builder)
}

fn secrets() -> &'static Mutex<Vec<String>> {
    static SECRETS: Mutex<Vec<String>> = Mutex::new(Vec::new());
    &SECRETS
}

fn remember_secret(secret: &str) {
    let mut secrets = secrets().lock().unwrap_or_else(PoisonError::into_inner);
    if !secrets.iter().any(|known| known == secret) {
        secrets.push(secret.to_string());
    }
}

/// `text` with every secret the client knows of (from the environment or the shared files)
/// replaced by `***`.
pub(super) fn mask_secrets(mut text: String) -> String {
    let from_env = ["AWS_SECRET_ACCESS_KEY", "AWS_SESSION_TOKEN"]
        .into_iter()
        .filter_map(|variable| std::env::var(variable).ok());
    let known = secrets()
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .clone();
    for secret in from_env.chain(known) {
        // A value this short would mask ordinary words; no real secret is.
        if secret.len() >= 8 {
            text = text.replace(&secret, "***");
        }
    }
    text
}

/// An object-store error with its causes, masked. object_store's retry error says how long it
/// tried (`Error performing GET URL in 1.2s, after 6 retries, … - CAUSE`): that is cut to
/// `Error performing GET URL: CAUSE`, so that a skipped input's reason in a manifest holds no
/// clock time.
fn describe(error: &dyn std::error::Error) -> String {
    const RETRIED: &str = "Error performing ";
    let mut chain = vec![error.to_string()];
    let mut source = error.source();
    while let Some(cause) = source {
        chain.push(cause.to_string());
        source = cause.source();
    }
    // The retry error itself: `Error performing METHOD URL in …`, followed by its cause.
    let is_retry = |cause: &str| {
        cause.starts_with(RETRIED)
            && cause
                .split_once(" in ")
                .is_some_and(|(request, _)| request.split(' ').count() == 4)
    };
    let mut cuts = Vec::new();
    for (at, cause) in chain.iter().enumerate() {
        if let (true, Some((request, _)), Some(inner)) =
            (is_retry(cause), cause.split_once(" in "), chain.get(at + 1))
        {
            cuts.push((cause.clone(), format!("{request}: {inner}")));
        }
    }
    let cut = |text: &str| {
        cuts.iter().fold(text.to_string(), |text, (long, short)| {
            text.replace(long, short)
        })
    };
    let mut text = cut(&chain[0]);
    for cause in &chain[1..] {
        let cause = cut(cause);
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    mask(&text)
}

fn object_path(url: &ObjectUrl) -> Result<ObjectPath> {
    ObjectPath::parse(&url.key).map_err(|error| anyhow!("{url}: {}", describe(&error)))
}

fn failed(what: &str, url: &ObjectUrl, error: &object_store::Error) -> anyhow::Error {
    anyhow!("{what} {}: {}", mask(&url.to_string()), describe(error))
}

/// The size of the object at `url`, or `None` when there is none.
pub fn head(url: &ObjectUrl) -> Result<Option<u64>> {
    if url.key.is_empty() {
        return Ok(None);
    }
    let bucket = bucket(&url.bucket)?;
    let path = object_path(url)?;
    match block_on(bucket.store.head(&path))? {
        Ok(meta) => Ok(Some(meta.size)),
        Err(object_store::Error::NotFound { .. }) => Ok(None),
        Err(error) => Err(failed("looking up", url, &error)),
    }
}

/// Every object under the prefix `url` (recursively), `(key, size)`, sorted by key.
pub fn list(url: &ObjectUrl) -> Result<Vec<(String, u64)>> {
    let bucket = bucket(&url.bucket)?;
    let mut found = Vec::new();
    let mut prefixes = vec![url.key.clone()];
    while let Some(prefix) = prefixes.pop() {
        let path = match prefix.is_empty() {
            true => None,
            false => Some(object_path(&url.join_key(&prefix))?),
        };
        let listed = block_on(bucket.store.list_with_delimiter(path.as_ref()))?
            .map_err(|error| failed("listing", &url.join_key(&prefix), &error))?;
        found.extend(
            listed
                .objects
                .into_iter()
                .map(|meta| (meta.location.as_ref().to_string(), meta.size)),
        );
        prefixes.extend(
            listed
                .common_prefixes
                .into_iter()
                .map(|path| path.as_ref().to_string()),
        );
    }
    found.sort();
    Ok(found)
}

/// A small object (a manifest), whole; `None` when there is none.
pub fn get_json(url: &ObjectUrl) -> Result<Option<Vec<u8>>> {
    let bucket = bucket(&url.bucket)?;
    let path = object_path(url)?;
    let got = match block_on(bucket.store.get(&path))? {
        Ok(got) => got,
        Err(object_store::Error::NotFound { .. }) => return Ok(None),
        Err(error) => return Err(failed("reading", url, &error)),
    };
    if got.meta.size > MAX_JSON_BYTES {
        bail!(
            "{url} is {} bytes, more than the {MAX_JSON_BYTES} a manifest may have",
            got.meta.size
        );
    }
    let bytes = block_on(got.bytes())?.map_err(|error| failed("reading", url, &error))?;
    Ok(Some(bytes.to_vec()))
}

/// Upload `bytes` as the object `url`, complete (one PUT).
pub fn put_bytes(url: &ObjectUrl, bytes: Vec<u8>) -> Result<()> {
    let bucket = bucket(&url.bucket)?;
    let path = object_path(url)?;
    block_on(bucket.store.put(&path, PutPayload::from(bytes)))?
        .map_err(|error| failed("uploading", url, &error))?;
    Ok(())
}

/// Upload the local file `file` as the object `url`: one PUT up to [`PART_SIZE`], else a
/// multipart upload of parts of that size, completed at the end (aborted on an error), so the
/// object appears complete or not at all.
pub fn put_file(url: &ObjectUrl, file: &Path) -> Result<()> {
    let size = std::fs::metadata(file)
        .with_context(|| format!("reading {}", file.display()))?
        .len();
    if size <= PART_SIZE as u64 {
        let bytes = std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
        return put_bytes(url, bytes);
    }
    let bucket = bucket(&url.bucket)?;
    let path = object_path(url)?;
    let mut upload = block_on(bucket.store.put_multipart(&path))?
        .map_err(|error| failed("starting the upload of", url, &error))?;
    let mut reader =
        std::fs::File::open(file).with_context(|| format!("reading {}", file.display()))?;
    let sent = (|| -> Result<()> {
        loop {
            let mut part = Vec::with_capacity(PART_SIZE);
            (&mut reader)
                .take(PART_SIZE as u64)
                .read_to_end(&mut part)
                .with_context(|| format!("reading {}", file.display()))?;
            if part.is_empty() {
                break;
            }
            block_on(upload.put_part(PutPayload::from(part)))?
                .map_err(|error| failed("uploading a part of", url, &error))?;
        }
        block_on(upload.complete())?.map_err(|error| failed("completing", url, &error))?;
        Ok(())
    })();
    if sent.is_err() {
        // Parts of an upload never completed are invisible, but stored until aborted.
        let _ = block_on(upload.abort());
    }
    sent
}

pub fn delete(url: &ObjectUrl) -> Result<()> {
    let bucket = bucket(&url.bucket)?;
    let path = object_path(url)?;
    match block_on(bucket.store.delete(&path))? {
        Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
        Err(error) => Err(failed("deleting", url, &error)),
    }
}

/// An object of a known size, to read with seeks as a recording is. Its clones share its hash.
#[derive(Debug, Clone)]
pub struct Object {
    bucket: Arc<Bucket>,
    url: ObjectUrl,
    path: ObjectPath,
    size: u64,
    hash: Arc<PrefixHash>,
}

impl Object {
    /// The object at `url`, of `size` bytes (as listed).
    pub fn new(url: &ObjectUrl, size: u64) -> Result<Object> {
        Ok(Object {
            bucket: bucket(&url.bucket)?,
            url: url.clone(),
            path: object_path(url)?,
            size,
            hash: Arc::default(),
        })
    }

    pub fn reader(&self) -> ObjectReader {
        ObjectReader::new(self.clone())
    }
}

/// What an [`ObjectReader`] reads from: an object's size and its bytes by range.
pub trait Ranges {
    fn size(&self) -> u64;
    /// The bytes `start..end`, all of them.
    fn read_range(&self, start: u64, end: u64) -> std::io::Result<Vec<u8>>;
}

impl Ranges for Object {
    fn size(&self) -> u64 {
        self.size
    }

    /// One range request (retried as every request is). An object shorter than its listed size
    /// is an error: it changed while it was read.
    fn read_range(&self, start: u64, end: u64) -> std::io::Result<Vec<u8>> {
        let range = start..end;
        let bytes = block_on(self.bucket.store.get_range(&self.path, range.clone()))
            .map_err(std::io::Error::other)?
            .map_err(|error| std::io::Error::other(failed("reading", &self.url, &error)))?;
        if bytes.len() as u64 != end - start {
            return Err(std::io::Error::other(format!(
                "reading {}: {} bytes at offset {start}, not the {} asked for: the object \
                 changed while it was read",
                self.url,
                bytes.len(),
                end - start
            )));
        }
        tracing::trace!("{}: read bytes {start}..{end}", self.url);
        self.hash.feed(start, &bytes);
        Ok(Vec::from(bytes))
    }
}

impl<R: Ranges> ObjectReader<R> {
    pub fn new(object: R) -> ObjectReader<R> {
        ObjectReader {
            object,
            position: 0,
            buffer: Vec::new(),
            buffer_start: 0,
            fetched_up_to: 0,
            read_ahead: FIRST_READ_AHEAD,
        }
    }
}

impl Object {
    /// The size and BLAKE3 of the whole object: from the bytes read so far (by any reader of it
    /// or of a clone) from its start on, and what those did not cover, read now.
    pub fn hash(&self) -> Result<(u64, String)> {
        loop {
            let from = self.hash.up_to();
            if from >= self.size {
                break;
            }
            self.read_range(from, self.size.min(from + READ_AHEAD as u64))?;
        }
        Ok(self.hash.finish())
    }

    /// Copy the whole object into the local file `file`.
    pub fn download(&self, file: &Path) -> Result<()> {
        let mut out =
            std::fs::File::create(file).with_context(|| format!("creating {}", file.display()))?;
        std::io::copy(&mut self.reader(), &mut out)?;
        out.sync_all()
            .with_context(|| format!("writing {}", file.display()))
    }
}

impl RecordingBytes for Object {
    fn size(&self) -> u64 {
        self.size
    }

    fn open(&self) -> std::io::Result<Box<dyn ReadSeek>> {
        Ok(Box::new(self.reader()))
    }
}

/// `Read + Seek` over an object: a seek costs nothing, a read is served from the read-ahead
/// buffer or fetches the read-ahead's bytes from where it is ([`FIRST_READ_AHEAD`] after a seek,
/// twice as many as the last time when reading on where the last fetch ended, up to
/// [`READ_AHEAD`]); a read at least that large fetches just what it asks for, straight into its
/// buffer.
pub struct ObjectReader<R = Object> {
    object: R,
    position: u64,
    buffer: Vec<u8>,
    /// The object offset of `buffer[0]`.
    buffer_start: u64,
    /// Where the last fetch ended: a read from there reads on in order.
    fetched_up_to: u64,
    read_ahead: usize,
}

impl<R: Ranges> Read for ObjectReader<R> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        let size = self.object.size();
        if out.is_empty() || self.position >= size {
            return Ok(0);
        }
        let buffered = self.buffer_start..self.buffer_start + self.buffer.len() as u64;
        if !buffered.contains(&self.position) {
            self.read_ahead = match self.position == self.fetched_up_to && self.position > 0 {
                true => (self.read_ahead * 2).min(READ_AHEAD),
                false => FIRST_READ_AHEAD,
            };
            let wanted = (out.len().max(self.read_ahead) as u64).min(size - self.position);
            let end = self.position + wanted;
            self.fetched_up_to = end;
            if out.len() as u64 >= wanted {
                let bytes = self.object.read_range(self.position, end)?;
                out[..bytes.len()].copy_from_slice(&bytes);
                self.position = end;
                return Ok(bytes.len());
            }
            self.buffer = self.object.read_range(self.position, end)?;
            self.buffer_start = self.position;
        }
        let offset = (self.position - self.buffer_start) as usize;
        let count = out.len().min(self.buffer.len() - offset);
        out[..count].copy_from_slice(&self.buffer[offset..offset + count]);
        self.position += count as u64;
        Ok(count)
    }
}

impl<R: Ranges> Seek for ObjectReader<R> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let position = match to {
            SeekFrom::Start(offset) => Some(offset),
            SeekFrom::End(delta) => self.object.size().checked_add_signed(delta),
            SeekFrom::Current(delta) => self.position.checked_add_signed(delta),
        };
        let Some(position) = position else {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "seek before the start of the object",
            ));
        };
        self.position = position;
        Ok(position)
    }
}

impl ObjectUrl {
    /// The URL of the key `key` in this URL's bucket.
    fn join_key(&self, key: &str) -> ObjectUrl {
        ObjectUrl {
            bucket: self.bucket.clone(),
            key: key.trim_end_matches('/').to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;

    /// Bytes in memory, each range read recorded.
    struct Recorded {
        bytes: Vec<u8>,
        reads: RefCell<Vec<(u64, u64)>>,
    }

    impl Ranges for &Recorded {
        fn size(&self) -> u64 {
            self.bytes.len() as u64
        }

        fn read_range(&self, start: u64, end: u64) -> std::io::Result<Vec<u8>> {
            assert!(start < end && end <= self.size(), "{start}..{end}");
            self.reads.borrow_mut().push((start, end));
            Ok(self.bytes[start as usize..end as usize].to_vec())
        }
    }

    fn recorded(size: usize) -> Recorded {
        Recorded {
            bytes: (0..size).map(|i| (i * 7 + i / 251) as u8).collect(),
            reads: RefCell::new(Vec::new()),
        }
    }

    const K: u64 = 1 << 10;
    const M: u64 = 1 << 20;

    #[test]
    fn reading_in_order_doubles_the_read_ahead_up_to_its_limit() {
        let object = recorded(40 << 20);
        let mut all = Vec::new();
        // Small reads, as the framing's 64 KiB and a hash's 8 KiB are.
        std::io::copy(&mut ObjectReader::new(&object), &mut all).unwrap();
        assert!(all == object.bytes);
        let sizes: Vec<u64> = object.reads.borrow().iter().map(|(a, b)| b - a).collect();
        // 64 KiB, 128 KiB, … 4 MiB (127 × 64 KiB in all), then 8 MiB at a time: by hand,
        // 40 MiB − 8128 KiB = 32832 KiB = 4 × 8 MiB + 64 KiB.
        let mut wanted: Vec<u64> = (0..7).map(|i| (64 * K) << i).collect();
        wanted.extend([8 * M; 4]);
        wanted.push(64 * K);
        assert_eq!(sizes, wanted);
    }

    #[test]
    fn a_seek_starts_the_read_ahead_again_and_large_reads_go_straight_through() {
        let object = recorded(20 << 20);
        let mut reader = ObjectReader::new(&object);
        let mut footer = [0u8; 36];
        reader.seek(SeekFrom::End(-36)).unwrap();
        reader.read_exact(&mut footer).unwrap();
        assert_eq!(footer[..], object.bytes[object.bytes.len() - 36..]);
        // The magic, then a 9 MiB record: one read of just the record, no read-ahead past it.
        reader.seek(SeekFrom::Start(0)).unwrap();
        let mut magic = [0u8; 8];
        reader.read_exact(&mut magic).unwrap();
        let mut record = vec![0u8; 9 << 20];
        reader.seek(SeekFrom::Start(M)).unwrap();
        reader.read_exact(&mut record).unwrap();
        assert!(record[..] == object.bytes[M as usize..(M + (9 << 20)) as usize]);
        let size = object.bytes.len() as u64;
        assert_eq!(
            *object.reads.borrow(),
            [(size - 36, size), (0, 64 * K), (M, M + (9 << 20))]
        );
        // Past the end: nothing, without a request; before the start: an error.
        reader.seek(SeekFrom::Start(size + 5)).unwrap();
        assert_eq!(reader.read(&mut magic).unwrap(), 0);
        assert!(reader.seek(SeekFrom::Current(-(size as i64) - 6)).is_err());
        assert_eq!(object.reads.borrow().len(), 3);
    }

    /// An error chain of object_store's shape: each level's text holds the next one's.
    #[derive(Debug)]
    struct Level(String, Option<Box<Level>>);

    impl std::fmt::Display for Level {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "{}", self.0)
        }
    }

    impl std::error::Error for Level {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            self.1.as_deref().map(|level| level as _)
        }
    }

    #[test]
    fn retry_errors_lose_their_clock_time_and_keep_their_cause() {
        let cause = "Server returned non-2xx status code: 503 Service Unavailable: SlowDown";
        let retry = format!(
            "Error performing GET http://h:9000/lab/rec/a.mcap in 1.52s, after 6 retries, \
             max_retries: 6, retry_timeout: 60s  - {cause}"
        );
        let list = format!("Error performing list request: {retry}");
        let chain = Level(
            format!("Generic S3 error: {list}"),
            Some(Box::new(Level(
                list.clone(),
                Some(Box::new(Level(
                    retry,
                    Some(Box::new(Level(cause.into(), None))),
                ))),
            ))),
        );
        assert_eq!(
            describe(&chain),
            format!(
                "Generic S3 error: Error performing list request: Error performing GET \
                 http://h:9000/lab/rec/a.mcap: {cause}"
            )
        );
    }
}
