//! Uploads larger than one part (`PART_SIZE`): a multipart upload, completed, byte for byte, also
//! through a server that fails every third request. Its own test binary: the client in this
//! process takes its settings from the process's environment, which is set once, here.

mod common;

use common::s3::*;
use common::*;
use tgm::storage::s3::{put_file, PART_SIZE};
use tgm::storage::ObjectUrl;

#[test]
fn a_file_larger_than_a_part_is_uploaded_whole_in_parts_through_failures() {
    let Some(server) = moto() else { return };
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("proxy.log");
    let flaky = proxy(&server, &["--fail-every", "3", "--fault", "mixed"], &log);
    // This binary holds this one test, so no other thread reads the environment meanwhile.
    for (variable, value) in [
        ("AWS_ACCESS_KEY_ID", ACCESS_KEY),
        ("AWS_SECRET_ACCESS_KEY", SECRET_KEY),
        ("AWS_REGION", "us-east-1"),
        ("AWS_ENDPOINT_URL", flaky.endpoint().as_str()),
        ("AWS_ALLOW_HTTP", "true"),
    ] {
        std::env::set_var(variable, value);
    }
    // Two and a half parts of bytes that repeat nowhere within a part.
    let size = PART_SIZE * 5 / 2;
    let bytes: Vec<u8> = (0..size as u64)
        .map(|i| (i.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 56) as u8)
        .collect();
    let file = dir.path().join("big.bin");
    std::fs::write(&file, &bytes).unwrap();
    let url = ObjectUrl {
        bucket: "lab".into(),
        key: "uploads/big.bin".into(),
    };
    put_file(&url, &file).unwrap();

    let copy = dir.path().join("copy");
    let output = s3_client(
        &server,
        &["get", "s3://lab/uploads/", copy.to_str().unwrap()],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(std::fs::read(copy.join("big.bin")).unwrap() == bytes);
    // Three parts went up (POST ?uploads, three PUT ?partNumber=, POST ?uploadId), and some
    // requests failed on the way.
    let log = std::fs::read_to_string(&log).unwrap();
    let parts: std::collections::BTreeSet<&str> = log
        .lines()
        .filter(|line| line.contains(" PUT ") && line.ends_with(" 200"))
        .filter_map(|line| line.split("partNumber=").nth(1))
        .map(|rest| rest.split('&').next().unwrap_or(rest))
        .collect();
    assert_eq!(parts.len(), 3, "{log}");
    assert!(log.lines().any(|line| line.ends_with(" 503")), "{log}");
}
