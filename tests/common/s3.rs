//! moto's S3 server, the fault proxy in front of it (`tests/python/s3_fault_proxy.py`) and boto3
//! (`tests/python/s3_client.py`), for the tests of `s3://` inputs and outputs.

use super::{dataset_bytes, python_with, repo, stderr, stdout};
use std::io::{BufRead, BufReader};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The credentials every test uses: the secret must never be printed.
pub const ACCESS_KEY: &str = "AKIATGMTESTKEY000001";
pub const SECRET_KEY: &str = "tgmTestSecretKey/doNotPrint+0123456789ab";

/// A process ended when the test ends, however it ends.
pub struct Service {
    child: Child,
    pub port: u16,
}

impl Drop for Service {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Service {
    pub fn endpoint(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }
}

pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|listener| listener.local_addr())
        .map(|address| address.port())
        .expect("a free port")
}

/// moto's S3 server on a free port, with one bucket `lab`; `None` (after a skip) without moto.
pub fn moto() -> Option<Service> {
    if !python_with(&["moto", "boto3", "flask", "werkzeug"]) {
        return None;
    }
    let port = free_port();
    let child = Command::new("python3")
        .args([
            "-m",
            "moto.server",
            "-H",
            "127.0.0.1",
            "-p",
            &port.to_string(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("python3 -m moto.server starts");
    let server = Service { child, port };
    let deadline = Instant::now() + Duration::from_secs(60);
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "moto's server did not start");
        std::thread::sleep(Duration::from_millis(100));
    }
    let output = s3_client(&server, &["bucket", "lab"]);
    assert!(output.status.success(), "{}", stderr(&output));
    Some(server)
}

/// The fault proxy in front of `upstream`, with `faults` (its options).
pub fn proxy(upstream: &Service, faults: &[&str], log: &Path) -> Service {
    let mut child = Command::new("python3")
        .arg(repo().join("tests/python/s3_fault_proxy.py"))
        .args(["--upstream", &upstream.endpoint()])
        .args(faults)
        .arg("--log")
        .arg(log)
        .stdout(Stdio::piped())
        .spawn()
        .expect("the fault proxy starts");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let port = line
        .trim()
        .strip_prefix("PORT ")
        .and_then(|port| port.parse().ok())
        .unwrap_or_else(|| panic!("the proxy said {line:?}"));
    Service { child, port }
}

/// boto3 on `server`: see tests/python/s3_client.py.
pub fn s3_client(server: &Service, args: &[&str]) -> Output {
    Command::new("python3")
        .arg(repo().join("tests/python/s3_client.py"))
        .arg(server.endpoint())
        .args(args)
        .env("AWS_ACCESS_KEY_ID", ACCESS_KEY)
        .env("AWS_SECRET_ACCESS_KEY", SECRET_KEY)
        .output()
        .expect("python3 runs")
}

/// The keys under `url` (relative to it), by boto3.
pub fn keys(server: &Service, url: &str) -> Vec<String> {
    let output = s3_client(server, &["ls", url]);
    assert!(output.status.success(), "{}", stderr(&output));
    stdout(&output)
        .lines()
        .filter_map(|line| line.split_once(' ').map(|(key, _)| key.to_string()))
        .collect()
}

/// The dataset at `url`, downloaded by boto3 into `into`.
pub fn download(server: &Service, url: &str, into: &Path) -> Vec<Vec<u8>> {
    let output = s3_client(server, &["get", url, into.to_str().unwrap()]);
    assert!(output.status.success(), "{}", stderr(&output));
    dataset_bytes(into)
}
