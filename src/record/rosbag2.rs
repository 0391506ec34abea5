//! rosbag2 bags as inputs. ROS 2's `ros2 bag record` (and the rosbags Python package) writes a
//! bag as a folder: `metadata.yaml` beside the storage files, one MCAP file unless the recording
//! was split by size or duration. A bag of one MCAP file is one recording, and its session id,
//! when neither a topic map nor the file gives one, is the folder's name (the bag's name), not
//! the file's (`<bag>_0.mcap`). The folder is recognised by its `metadata.yaml`, which is read
//! only for the bag's `custom_data` (`ros2 bag record --custom-data key=value`): the MCAP file
//! carries the channels, schemas and messages.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The file that marks a rosbag2 bag.
pub const METADATA: &str = "metadata.yaml";

/// Whether `folder` is a rosbag2 bag.
pub fn is_bag(folder: &Path) -> bool {
    folder.is_dir() && folder.join(METADATA).is_file()
}

/// The one MCAP file of the bag `folder`; `Err` says why the bag cannot be read as one
/// recording.
pub fn recording_of(folder: &Path) -> Result<PathBuf, String> {
    let entries = std::fs::read_dir(folder)
        .map_err(|error| format!("reading the bag {}: {error}", folder.display()))?;
    let mut mcap = Vec::new();
    let mut other_storage = Vec::new();
    for entry in entries {
        let path = entry
            .map_err(|error| format!("reading the bag {}: {error}", folder.display()))?
            .path();
        match path.extension().and_then(|extension| extension.to_str()) {
            Some("mcap") => mcap.push(path),
            Some("db3" | "zstd") => other_storage.push(path),
            _ => {}
        }
    }
    mcap.sort();
    match mcap.len() {
        1 => Ok(mcap.remove(0)),
        0 if !other_storage.is_empty() => Err(format!(
            "the rosbag2 bag {} is not stored as MCAP ({}); convert it first, with `ros2 bag \
             convert` and storage_id mcap",
            folder.display(),
            other_storage[0].display()
        )),
        0 => Err(format!(
            "the rosbag2 bag {} has no .mcap file beside its {METADATA}",
            folder.display()
        )),
        count => Err(format!(
            "the rosbag2 bag {} is split into {count} MCAP files, one session in several files, \
             which tgm does not read; merge them into one first (`mcap merge`, or `ros2 bag \
             convert`)",
            folder.display()
        )),
    }
}

/// The bag's name, when `recording` is the MCAP file of a rosbag2 bag.
pub fn bag_name(recording: &Path) -> Option<String> {
    let folder = recording.parent()?;
    if !folder.join(METADATA).is_file() {
        return None;
    }
    let folder = std::fs::canonicalize(folder).ok()?;
    Some(folder.file_name()?.to_string_lossy().into_owned())
}

/// The `custom_data` of the bag whose MCAP file is `recording` (`None` when it is no bag's, or
/// the bag has none); `Err` names the metadata.yaml that cannot be read.
pub fn custom_data(recording: &Path) -> Result<Option<BTreeMap<String, String>>, String> {
    let Some(folder) = recording.parent() else {
        return Ok(None);
    };
    let metadata = folder.join(METADATA);
    if !metadata.is_file() {
        return Ok(None);
    }
    let problem = |detail: String| format!("{}: {detail}", metadata.display());
    let text = std::fs::read_to_string(&metadata).map_err(|error| problem(error.to_string()))?;
    let documents = yaml_rust2::YamlLoader::load_from_str(&text)
        .map_err(|error| problem(format!("not YAML: {error}")))?;
    let Some(document) = documents.first() else {
        return Ok(None);
    };
    let custom = &document["rosbag2_bagfile_information"]["custom_data"];
    if custom.is_badvalue() || custom.is_null() {
        return Ok(None);
    }
    let Some(entries) = custom.as_hash() else {
        return Err(problem(
            "custom_data is not a mapping of keys to values".into(),
        ));
    };
    let mut data = BTreeMap::new();
    for (key, value) in entries {
        // rosbag2 writes every custom value as a string; YAML may read `7` or `true` as others.
        let text = |yaml: &yaml_rust2::Yaml| match yaml {
            yaml_rust2::Yaml::String(text) | yaml_rust2::Yaml::Real(text) => Some(text.clone()),
            yaml_rust2::Yaml::Integer(number) => Some(number.to_string()),
            yaml_rust2::Yaml::Boolean(flag) => Some(flag.to_string()),
            _ => None,
        };
        match (text(key), text(value)) {
            (Some(key), Some(value)) => {
                data.insert(key, value);
            }
            _ => {
                return Err(problem(format!(
                    "custom_data entry {key:?}: {value:?} is not a key and a single value"
                )))
            }
        }
    }
    Ok(Some(data))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_data_is_read_from_the_bags_metadata() {
        let dir = tempfile::tempdir().unwrap();
        let recording = dir.path().join("bag_0.mcap");
        assert_eq!(
            custom_data(&recording),
            Ok(None),
            "no metadata.yaml: no bag"
        );
        let metadata = dir.path().join(METADATA);
        std::fs::write(
            &metadata,
            "rosbag2_bagfile_information:\n  version: 9\n  custom_data:\n    session_id: exp-7\n    \
             run: 12\n    participants: 'b,a'\n",
        )
        .unwrap();
        let data = custom_data(&recording).unwrap().unwrap();
        let entries: Vec<(&str, &str)> =
            data.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
        assert_eq!(
            entries,
            [
                ("participants", "b,a"),
                ("run", "12"),
                ("session_id", "exp-7")
            ]
        );
        std::fs::write(&metadata, "rosbag2_bagfile_information:\n  version: 9\n").unwrap();
        assert_eq!(custom_data(&recording), Ok(None));
        for bad in [
            "rosbag2_bagfile_information:\n  custom_data: [a, b]\n",
            "rosbag2_bagfile_information:\n  custom_data:\n    roster: [a, b]\n",
            "rosbag2_bagfile_information: {custom_data: \"",
        ] {
            std::fs::write(&metadata, bad).unwrap();
            let problem = custom_data(&recording).unwrap_err();
            assert!(
                problem.starts_with(&metadata.display().to_string()),
                "{problem}"
            );
        }
    }

    #[test]
    fn a_bag_is_its_one_mcap_file_named_by_its_folder() {
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("lab-3");
        std::fs::create_dir(&bag).unwrap();
        assert!(!is_bag(&bag));
        std::fs::write(bag.join(METADATA), "rosbag2_bagfile_information: {}\n").unwrap();
        assert!(is_bag(&bag));
        let error = recording_of(&bag).unwrap_err();
        assert!(error.contains("no .mcap file"), "{error}");
        std::fs::write(bag.join("lab-3_0.mcap"), b"").unwrap();
        let file = recording_of(&bag).unwrap();
        assert_eq!(file, bag.join("lab-3_0.mcap"));
        assert_eq!(bag_name(&file).as_deref(), Some("lab-3"));
        std::fs::write(bag.join("lab-3_1.mcap"), b"").unwrap();
        let error = recording_of(&bag).unwrap_err();
        assert!(error.contains("split into 2 MCAP files"), "{error}");
        assert_eq!(bag_name(&dir.path().join("loose.mcap")), None);
    }
}
