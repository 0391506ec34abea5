//! Where recordings are read from and datasets and parts are written to: a local path, or a
//! prefix in S3-compatible object storage (`s3://bucket/prefix/`).
//!
//! Inputs in object storage are listed (every `.mcap` object under the prefix, sorted as a
//! folder's files are) and read with range requests through a bounded read-ahead buffer
//! ([`s3::ObjectReader`]), so the reader seeks the summary and the chunk index as it does in a
//! file. Outputs are built in a local staging folder exactly as a local output is, then uploaded
//! object by object, the manifest last ([`output`]): a dataset or part in object storage is
//! complete once its manifest is there, and a reader that looks for the manifest never sees one
//! half-written.

pub mod credentials;
pub mod local;
pub mod output;
pub mod prefix_hash;
pub mod s3;

use std::fmt;
use std::path::{Path, PathBuf};

/// A local path, or a place in object storage.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    Local(PathBuf),
    S3(ObjectUrl),
}

/// `s3://bucket/key`: an object, or a prefix (a "folder") of objects.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct ObjectUrl {
    pub bucket: String,
    /// The key without a leading or trailing `/` (empty: the bucket's root).
    pub key: String,
}

impl ObjectUrl {
    /// The object or prefix `name` (a `/`-separated relative key) under this prefix.
    pub fn join(&self, name: &str) -> ObjectUrl {
        let key = match (self.key.is_empty(), name.trim_matches('/')) {
            (_, "") => self.key.clone(),
            (true, name) => name.to_string(),
            (false, name) => format!("{}/{name}", self.key),
        };
        ObjectUrl {
            bucket: self.bucket.clone(),
            key,
        }
    }

    /// The key as a prefix of the keys under it: `key/`, or empty for the bucket's root.
    pub fn prefix(&self) -> String {
        match self.key.is_empty() {
            true => String::new(),
            false => format!("{}/", self.key),
        }
    }

    /// The last segment of the key (empty for the bucket's root).
    pub fn name(&self) -> &str {
        self.key.rsplit('/').next().unwrap_or_default()
    }
}

impl fmt::Display for ObjectUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "s3://{}/{}", self.bucket, self.key)
    }
}

impl Location {
    /// A command-line argument: `s3://bucket/prefix/`, `file:///path`, or a local path.
    pub fn parse(text: &std::ffi::OsStr) -> Result<Location, String> {
        let Some(utf8) = text.to_str() else {
            return Ok(Location::Local(PathBuf::from(text)));
        };
        let Some((scheme, rest)) = url_scheme(utf8) else {
            return Ok(Location::Local(PathBuf::from(text)));
        };
        match scheme.to_ascii_lowercase().as_str() {
            "s3" => parse_s3(rest).map(Location::S3),
            "file" => parse_file(rest).map(Location::Local),
            _ => Err(format!(
                "{scheme}:// is not a storage tgm reads or writes: give a local path, \
                 file:///path or s3://bucket/prefix/"
            )),
        }
    }

    /// `name` (a relative, `/`-separated path) inside this folder or prefix.
    pub fn join(&self, name: &str) -> Location {
        match self {
            Location::Local(path) => Location::Local(path.join(name)),
            Location::S3(url) => Location::S3(url.join(name)),
        }
    }

    pub fn local(&self) -> Option<&Path> {
        match self {
            Location::Local(path) => Some(path),
            Location::S3(_) => None,
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Local(path) => write!(f, "{}", path.display()),
            Location::S3(url) => write!(f, "{url}"),
        }
    }
}

/// `(scheme, rest)` of `scheme://rest`, when `text` is a URL at all (a scheme is a letter, then
/// letters, digits, `+`, `-` or `.`). A local path with `://` further in is not one.
fn url_scheme(text: &str) -> Option<(&str, &str)> {
    let (scheme, rest) = text.split_once("://")?;
    let mut chars = scheme.chars();
    let first = chars.next()?;
    let is_scheme = first.is_ascii_alphabetic()
        && chars.all(|c| c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '.'));
    is_scheme.then_some((scheme, rest))
}

fn parse_s3(rest: &str) -> Result<ObjectUrl, String> {
    let (bucket, key) = rest.split_once('/').unwrap_or((rest, ""));
    // S3's rules for bucket names (3 to 63 of lowercase letters, digits, `.` and `-`), with
    // upper case allowed for the older buckets and other S3-compatible servers.
    let bucket_ok = (3..=63).contains(&bucket.len())
        && bucket
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_'));
    if !bucket_ok {
        return Err(format!(
            "s3://{rest}: {bucket:?} is not a bucket name (3 to 63 letters, digits, '.', '-')"
        ));
    }
    if key.contains('?') || key.contains('#') {
        return Err(format!(
            "s3://{bucket}/…: a key with '?' or '#' is refused (a URL's query or fragment is \
             no part of an object's name)"
        ));
    }
    let key = key.trim_end_matches('/');
    if key
        .split('/')
        .any(|segment| matches!(segment, "" | "." | ".."))
        && !key.is_empty()
    {
        return Err(format!(
            "s3://{bucket}/{key}: a key with an empty, '.' or '..' segment is refused"
        ));
    }
    Ok(ObjectUrl {
        bucket: bucket.to_string(),
        key: key.to_string(),
    })
}

/// `file:///abs/path` or `file://localhost/abs/path`, percent-escapes decoded.
fn parse_file(rest: &str) -> Result<PathBuf, String> {
    let path = rest.strip_prefix("localhost").unwrap_or(rest);
    if !path.starts_with('/') {
        return Err(format!(
            "file://{rest}: only local files (file:///path) are read"
        ));
    }
    let bytes = percent_decode(path).ok_or_else(|| format!("file://{rest}: a bad %-escape"))?;
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStringExt;
        Ok(PathBuf::from(std::ffi::OsString::from_vec(bytes)))
    }
    #[cfg(not(unix))]
    {
        String::from_utf8(bytes)
            .map(PathBuf::from)
            .map_err(|_| format!("file://{rest}: not UTF-8"))
    }
}

fn percent_decode(text: &str) -> Option<Vec<u8>> {
    let mut bytes = Vec::with_capacity(text.len());
    let mut rest = text.as_bytes();
    while let Some((&byte, tail)) = rest.split_first() {
        if byte == b'%' {
            let hex = std::str::from_utf8(tail.get(..2)?).ok()?;
            bytes.push(u8::from_str_radix(hex, 16).ok()?);
            rest = &tail[2..];
        } else {
            bytes.push(byte);
            rest = tail;
        }
    }
    Some(bytes)
}

/// `text` (an error or a URL) with whatever could be a credential masked: the user-info of a
/// URL (`https://user:secret@host`), a URL's query (a presigned URL's signature), and any secret
/// the S3 client was given (a secret key, a session token) wherever it appears.
pub fn mask(text: &str) -> String {
    let mut masked = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(at) = rest.find("://") {
        let (before, after) = rest.split_at(at + 3);
        masked.push_str(before);
        let end = after
            .find(|c: char| c.is_whitespace() || matches!(c, '"' | '\'' | '<' | '>' | '`'))
            .unwrap_or(after.len());
        let (url, tail) = after.split_at(end);
        let (authority, path) = url.split_at(url.find('/').unwrap_or(url.len()));
        match authority.rsplit_once('@') {
            Some((_, host)) => {
                masked.push_str("***@");
                masked.push_str(host);
            }
            None => masked.push_str(authority),
        }
        match path.split_once('?') {
            Some((path, query)) => {
                masked.push_str(path);
                masked.push_str("?***");
                // Punctuation after a URL is the sentence's, not the query's.
                let kept = query.len() - query.trim_end_matches([':', ',', ';', ')']).len();
                masked.push_str(&query[query.len() - kept..]);
            }
            None => masked.push_str(path),
        }
        rest = tail;
    }
    masked.push_str(rest);
    s3::mask_secrets(masked)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::OsStr;

    fn parse(text: &str) -> Result<Location, String> {
        Location::parse(OsStr::new(text))
    }

    fn s3(bucket: &str, key: &str) -> Location {
        Location::S3(ObjectUrl {
            bucket: bucket.into(),
            key: key.into(),
        })
    }

    #[test]
    fn arguments_are_urls_only_with_a_scheme() {
        assert_eq!(parse("s3://lab/sessions/"), Ok(s3("lab", "sessions")));
        assert_eq!(parse("s3://lab/a/b.mcap"), Ok(s3("lab", "a/b.mcap")));
        assert_eq!(parse("S3://lab"), Ok(s3("lab", "")));
        assert_eq!(parse("s3://lab/"), Ok(s3("lab", "")));
        assert_eq!(
            parse("file:///data/a%20b"),
            Ok(Location::Local("/data/a b".into()))
        );
        assert_eq!(
            parse("file://localhost/data"),
            Ok(Location::Local("/data".into()))
        );
        // Local paths, even with a colon or `://` past a first segment that is no scheme.
        assert_eq!(parse("a:b"), Ok(Location::Local("a:b".into())));
        assert_eq!(parse("./s3://x"), Ok(Location::Local("./s3://x".into())));
        assert_eq!(parse("rec.mcap"), Ok(Location::Local("rec.mcap".into())));
        for bad in [
            "gs://lab/x",
            "s3://",
            "s3://ab/x",
            "s3://lab/a//b",
            "s3://lab/a/../b",
            "s3://lab/a?x=1",
            "file://host/x",
            "file:///a%zz",
        ] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn keys_join_with_one_slash() {
        let root = ObjectUrl {
            bucket: "lab".into(),
            key: String::new(),
        };
        assert_eq!(root.join("a/b").key, "a/b");
        assert_eq!(root.prefix(), "");
        let parts = root.join("parts");
        assert_eq!(
            parts.join("part-0-of-2").to_string(),
            "s3://lab/parts/part-0-of-2"
        );
        assert_eq!(parts.prefix(), "parts/");
        assert_eq!(parts.join("x/y.mcap").name(), "y.mcap");
    }

    #[test]
    fn credentials_in_urls_are_masked() {
        assert_eq!(
            mask("GET https://u:p@host:9000/b/k?X-Amz-Signature=abc failed"),
            "GET https://***@host:9000/b/k?*** failed"
        );
        assert_eq!(mask("see \"http://h/b/k?sig\""), "see \"http://h/b/k?***\"");
        assert_eq!(
            mask("GET http://h/b?list-type=2: 503"),
            "GET http://h/b?***: 503"
        );
        assert_eq!(mask("no url here"), "no url here");
        assert_eq!(mask("s3://lab/sessions/a.mcap"), "s3://lab/sessions/a.mcap");
    }
}
