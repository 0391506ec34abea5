"""An HTTP proxy in front of an S3-compatible server that fails requests on purpose, for
tests/object_store.rs.

    python3 s3_fault_proxy.py --upstream http://127.0.0.1:PORT [--fail-every N] [--fault KIND]
        [--always-fail] [--fail-path TEXT] [--delay-put SECONDS] [--log FILE]

It listens on a free port of 127.0.0.1 and prints `PORT <n>` once it does. Requests are counted
from 1 in the order they arrive; the faults are deterministic in that count:

- `--fail-every N`: every N-th request fails, as `--fault` says: `503` (an S3 `SlowDown`
  error), `drop` (the connection is closed without an answer, after the request was read) or
  `mixed` (the two in turn, 503 first);
- `--always-fail`: every request is answered 503;
- `--fail-path TEXT`: every request whose path (not its query) contains TEXT is answered 503;
- `--delay-put SECONDS`: every PUT waits that long before it is passed on (a slow upload, to be
  killed in the middle).

Everything else is passed on to the upstream server unchanged (the Host header too, which the
client signed). `--log FILE` gets one line per request: `count method path key outcome`, where
`key` is the credential scope the request was signed with, `KEY-ID/DATE/REGION/s3/aws4_request`
(`-` for none; never the secret, which no request carries).
"""

import argparse
import http.client
import http.server
import socket
import sys
import threading
import time
import urllib.parse

HOP_BY_HOP = {
    "connection",
    "keep-alive",
    "proxy-connection",
    "transfer-encoding",
    "te",
    "trailer",
    "upgrade",
}

SLOW_DOWN = (
    b'<?xml version="1.0" encoding="UTF-8"?>\n'
    b"<Error><Code>SlowDown</Code><Message>injected by s3_fault_proxy</Message></Error>"
)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--upstream", required=True)
    parser.add_argument("--fail-every", type=int, default=0)
    parser.add_argument("--fault", choices=["503", "drop", "mixed"], default="503")
    parser.add_argument("--always-fail", action="store_true")
    parser.add_argument("--fail-path")
    parser.add_argument("--delay-put", type=float, default=0.0)
    parser.add_argument("--log")
    args = parser.parse_args()
    upstream = urllib.parse.urlsplit(args.upstream)
    lock = threading.Lock()
    state = {"count": 0, "faults": 0}
    log = open(args.log, "a", buffering=1) if args.log else None

    class Handler(http.server.BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def log_message(self, *_):
            pass

        def body(self):
            if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
                data = b""
                while True:
                    size = int(self.rfile.readline().split(b";")[0].strip(), 16)
                    if size == 0:
                        while self.rfile.readline() not in (b"\r\n", b"\n", b""):
                            pass
                        return data
                    data += self.rfile.read(size)
                    self.rfile.readline()
            return self.rfile.read(int(self.headers.get("Content-Length") or 0))

        def record(self, count, outcome):
            if log:
                authorization = self.headers.get("Authorization", "")
                key = authorization.partition("Credential=")[2].partition(",")[0] or "-"
                log.write(f"{count} {self.command} {self.path} {key} {outcome}\n")

        def fault(self, count):
            path = urllib.parse.urlsplit(self.path).path
            if args.always_fail or (args.fail_path and args.fail_path in path):
                return "503"
            if args.fail_every and count % args.fail_every == 0:
                with lock:
                    state["faults"] += 1
                    nth = state["faults"]
                if args.fault == "mixed":
                    return "503" if nth % 2 == 1 else "drop"
                return args.fault
            return None

        def handle_any(self):
            body = self.body()
            with lock:
                state["count"] += 1
                count = state["count"]
            fault = self.fault(count)
            if fault == "drop":
                self.record(count, "dropped")
                self.close_connection = True
                try:
                    self.connection.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                return
            if fault == "503":
                self.record(count, "503")
                self.send_response(503)
                self.send_header("Content-Type", "application/xml")
                self.send_header("Content-Length", str(len(SLOW_DOWN)))
                self.end_headers()
                if self.command != "HEAD":
                    self.wfile.write(SLOW_DOWN)
                return
            if self.command == "PUT" and args.delay_put:
                time.sleep(args.delay_put)
            connection = http.client.HTTPConnection(upstream.hostname, upstream.port, timeout=60)
            headers = {
                name: value
                for name, value in self.headers.items()
                if name.lower() not in HOP_BY_HOP and name.lower() != "content-length"
            }
            if body or self.command in ("PUT", "POST"):
                headers["Content-Length"] = str(len(body))
            connection.request(self.command, self.path, body=body, headers=headers)
            response = connection.getresponse()
            data = response.read()
            connection.close()
            self.record(count, str(response.status))
            self.send_response(response.status)
            length = None
            for name, value in response.getheaders():
                lower = name.lower()
                if lower in HOP_BY_HOP:
                    continue
                if lower == "content-length":
                    length = value
                    continue
                self.send_header(name, value)
            # A HEAD answer says the object's length without a body.
            if self.command == "HEAD":
                self.send_header("Content-Length", length or "0")
            else:
                self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(data)

        do_GET = do_PUT = do_POST = do_HEAD = do_DELETE = handle_any

    class Server(http.server.ThreadingHTTPServer):
        daemon_threads = True

        def handle_error(self, request, client_address):
            # A client killed mid-request (as a test does on purpose) is no error of the proxy.
            if not isinstance(sys.exc_info()[1], ConnectionError):
                super().handle_error(request, client_address)

    server = Server(("127.0.0.1", 0), Handler)
    print(f"PORT {server.server_address[1]}", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    sys.exit(main())
