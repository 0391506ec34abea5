//! The AWS shared files, for what the environment leaves out: `~/.aws/credentials`
//! (`AWS_SHARED_CREDENTIALS_FILE`) and `~/.aws/config` (`AWS_CONFIG_FILE`), profile
//! `AWS_PROFILE` (default `default`).
//!
//! object_store reads only environment variables (and instance or container metadata); the AWS
//! SDK for Rust, which reads these files, would add a second HTTP stack and dozens of crates
//! for a dozen lines of INI. Read here: the access key id, the secret key and the session token
//! from either file, the region and `endpoint_url` from the config file. A profile in the
//! credentials file is `[NAME]`; in the config file `[profile NAME]` (`[default]` for the
//! default). Nested settings (an indented `s3 =` block) and `credential_process`, SSO and role
//! profiles are not read: give such credentials through the environment.

use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// What one profile of the shared files holds.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Profile {
    pub access_key_id: Option<String>,
    pub secret_access_key: Option<String>,
    pub session_token: Option<String>,
    pub region: Option<String>,
    pub endpoint_url: Option<String>,
}

/// The profile the environment names, from the shared files (empty when there are none). A
/// profile named by `AWS_PROFILE` that neither file holds is an error.
pub fn profile() -> Result<Profile> {
    let named = std::env::var("AWS_PROFILE")
        .ok()
        .filter(|name| !name.is_empty());
    let name = named.clone().unwrap_or_else(|| "default".to_string());
    let home = std::env::var_os("HOME").map(PathBuf::from);
    let file = |variable: &str, default: &str| {
        std::env::var_os(variable)
            .map(PathBuf::from)
            .or_else(|| home.as_ref().map(|home| home.join(".aws").join(default)))
    };
    let read = |path: Option<PathBuf>| -> Result<Option<String>> {
        let Some(path) = path else { return Ok(None) };
        match std::fs::read_to_string(&path) {
            Ok(text) => Ok(Some(text)),
            Err(error) if error.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(error) => Err(error).with_context(|| format!("reading {}", path.display())),
        }
    };
    let credentials = read(file("AWS_SHARED_CREDENTIALS_FILE", "credentials"))?;
    let config = read(file("AWS_CONFIG_FILE", "config"))?;
    let from_credentials = credentials.as_deref().and_then(|text| section(text, &name));
    let config_section = match name.as_str() {
        "default" => "default".to_string(),
        other => format!("profile {other}"),
    };
    let from_config = config
        .as_deref()
        .and_then(|text| section(text, &config_section));
    if named.is_some() && from_credentials.is_none() && from_config.is_none() {
        bail!("AWS_PROFILE={name}: no such profile in the AWS credentials or config file");
    }
    let get = |key: &str| {
        from_credentials
            .as_ref()
            .and_then(|values| values.get(key))
            .or_else(|| from_config.as_ref().and_then(|values| values.get(key)))
            .cloned()
    };
    let from_config_only = |key: &str| from_config.as_ref().and_then(|v| v.get(key)).cloned();
    Ok(Profile {
        access_key_id: get("aws_access_key_id"),
        secret_access_key: get("aws_secret_access_key"),
        session_token: get("aws_session_token"),
        region: from_config_only("region"),
        endpoint_url: from_config_only("endpoint_url"),
    })
}

/// The `key = value` lines of the section `[name]` of an INI text (`None`: no such section).
/// Keys are lower case; comment lines start with `#` or `;`; indented lines belong to a nested
/// setting and are not read.
fn section(text: &str, name: &str) -> Option<BTreeMap<String, String>> {
    let mut found = None;
    let mut current = false;
    for line in text.lines() {
        let trimmed = line.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') || trimmed.starts_with(';') {
            continue;
        }
        if let Some(header) = trimmed.strip_prefix('[') {
            let header = header.strip_suffix(']').unwrap_or(header);
            let header: Vec<&str> = header.split_whitespace().collect();
            current = header.join(" ") == name;
            if current {
                found.get_or_insert_with(BTreeMap::new);
            }
            continue;
        }
        if !current || line.starts_with(char::is_whitespace) {
            continue;
        }
        if let (Some(values), Some((key, value))) = (found.as_mut(), trimmed.split_once('=')) {
            let value = value.trim();
            if !value.is_empty() {
                values.insert(key.trim().to_ascii_lowercase(), value.to_string());
            }
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    const CREDENTIALS: &str = "\
# a comment
[default]
aws_access_key_id = AKIDEFAULT
aws_secret_access_key=secret/with=equals

[lab]
AWS_ACCESS_KEY_ID = AKILAB
aws_secret_access_key = labsecret
aws_session_token =
";

    const CONFIG: &str = "\
[default]
region = eu-west-1
[profile  lab]
region = us-east-2
endpoint_url = http://127.0.0.1:9000
s3 =
  addressing_style = path
; the end
";

    #[test]
    fn sections_are_read_by_name() {
        let default = section(CREDENTIALS, "default").unwrap();
        assert_eq!(default["aws_access_key_id"], "AKIDEFAULT");
        assert_eq!(default["aws_secret_access_key"], "secret/with=equals");
        let lab = section(CREDENTIALS, "lab").unwrap();
        assert_eq!(lab["aws_access_key_id"], "AKILAB");
        // An empty value is no value.
        assert!(!lab.contains_key("aws_session_token"));
        assert!(section(CREDENTIALS, "other").is_none());

        let config = section(CONFIG, "profile lab").unwrap();
        assert_eq!(config["region"], "us-east-2");
        assert_eq!(config["endpoint_url"], "http://127.0.0.1:9000");
        // The nested block's lines are not settings of the profile.
        assert!(!config.contains_key("addressing_style"));
        assert_eq!(section(CONFIG, "default").unwrap()["region"], "eu-west-1");
    }
}
