#!/usr/bin/env python3
"""Probes jaguar-server as an attacker and an unlucky operator would, on loopback, bounded
(about two minutes): oversized and malformed requests, slow and idle clients, two writers of
one index, crashes during updates, shutdown with requests in flight. Prints one row per probe
with what happened and whether it met its bound; exit status 1 when one did not.

Usage: python3 scripts/probe-hardening.py [--bin build] [--index build/demo/demo.jgi]
       [--query build/demo/query.jpg] [--json FILE]
(after scripts/build.sh; the index and query are the demo's: bash scripts/run.sh makes them, or
jaguar-demo-data --out build/demo and jaguar-index build --images build/demo/covers --out
build/demo/demo.jgi). The index is copied: the probes' updates never touch the original.
"""
import argparse
import glob
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import zlib

TOKEN = "probe-token-0123456789abcdef"
RSS_BOUND_MB = 512
DELAY_BOUND_S = 1.0


def rss_mb(pid, field="VmHWM"):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    return 0.0


def connect(port, timeout=30):
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def read_response(s, timeout=30):
    """Status code and body of one response (None on a closed or reset connection)."""
    s.settimeout(timeout)
    data = b""
    try:
        while b"\r\n\r\n" not in data:
            chunk = s.recv(65536)
            if not chunk:
                return None, data
            data += chunk
        head, _, body = data.partition(b"\r\n\r\n")
        length = 0
        for line in head.split(b"\r\n")[1:]:
            k, _, v = line.partition(b":")
            if k.strip().lower() == b"content-length":
                length = int(v.strip())
        while len(body) < length:
            chunk = s.recv(65536)
            if not chunk:
                break
            body += chunk
        return int(head.split()[1]), body
    except (ConnectionResetError, BrokenPipeError, socket.timeout):
        return None, data


def request(port, method, path, body=b"", headers=None, timeout=30):
    h = {"Host": "probe", "Content-Length": str(len(body))}
    h.update(headers or {})
    s = connect(port, timeout)
    try:
        s.sendall(f"{method} {path} HTTP/1.1\r\n".encode() +
                  b"".join(f"{k}: {v}\r\n".encode() for k, v in h.items()) + b"\r\n" + body)
        return read_response(s, timeout)
    except (ConnectionResetError, BrokenPipeError):
        return None, b""
    finally:
        s.close()


def form(fields):
    boundary = "probeboundary7f3a"
    out = b""
    for name, (value, filename) in fields.items():
        disp = f'form-data; name="{name}"' + (f'; filename="{filename}"' if filename else "")
        out += f"--{boundary}\r\nContent-Disposition: {disp}\r\n\r\n".encode() + value + b"\r\n"
    return out + f"--{boundary}--\r\n".encode(), f"multipart/form-data; boundary={boundary}"


def add(port, id_bytes, image):
    body, ctype = form({"image": (image, "c.jpg"), "id": (id_bytes, None)})
    return request(port, "POST", "/v1/images", body,
                   {"Content-Type": ctype, "Authorization": "Bearer " + TOKEN})


class Server:
    def __init__(self, bin_dir, index, extra=(), token=True):
        self.log = tempfile.NamedTemporaryFile(prefix="probe-server-", suffix=".log", delete=False)
        port = [] if "--port" in extra else ["--port", "0"]
        args = [os.path.join(bin_dir, "host/jaguar-server"), "--index", index, *port, "--backend", "cpu",
                "--pipelines", "2", "--allow-other-extractor", *extra]
        env = dict(os.environ)
        if token:
            env["JAGUAR_ADMIN_TOKEN"] = TOKEN
        else:
            env.pop("JAGUAR_ADMIN_TOKEN", None)
        self.proc = subprocess.Popen(args, stderr=self.log, env=env)
        self.port = None
        for _ in range(600):
            text = open(self.log.name).read()
            if "listening on http://127.0.0.1:" in text:
                self.port = int(text.split("listening on http://127.0.0.1:")[1].split(";")[0].split()[0])
                break
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        if self.port:
            for _ in range(600):
                status, _ = request(self.port, "GET", "/readyz")
                if status == 200:
                    break
                time.sleep(0.05)

    def text(self):
        return open(self.log.name).read()

    def stop(self, sig=signal.SIGTERM):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            self.proc.wait(timeout=60)
        os.unlink(self.log.name)


def timed_query(port, jpeg):
    t = time.monotonic()
    status, body = request(port, "POST", "/v1/recognize", jpeg, {"Content-Type": "image/jpeg"})
    return time.monotonic() - t, status, body


def huge_header_jpeg(jpeg, w=4096, h=4096):
    """The query with its frame header saying w x h (the decoder fills what the data lacks)."""
    b = bytearray(jpeg)
    at = min((i for i in (b.find(b"\xff\xc0"), b.find(b"\xff\xc2")) if i > 0), default=-1)
    if at < 0:
        raise SystemExit("probe: no frame header in the query JPEG")
    b[at + 5:at + 7] = h.to_bytes(2, "big")
    b[at + 7:at + 9] = w.to_bytes(2, "big")
    return bytes(b)


def send_until_answered(s, piece, most):
    """Sends `piece` again and again (at most `most` bytes) until the server answers or closes;
    returns the bytes sent and the answer's status."""
    import select
    sent = 0
    try:
        while sent < most:
            if select.select([s], [], [], 0)[0]:
                break
            s.sendall(piece)
            sent += len(piece)
    except (BrokenPipeError, ConnectionResetError):
        pass
    status, _ = read_response(s, 5)
    return sent, status


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", default="build")
    ap.add_argument("--index", default="build/demo/demo.jgi")
    ap.add_argument("--query", default="build/demo/query.jpg")
    ap.add_argument("--json", help="also write the rows to this file")
    a = ap.parse_args()
    for path in (a.index, a.query, os.path.join(a.bin, "host/jaguar-server")):
        if not os.path.exists(path):
            raise SystemExit(f"probe: {path} is missing (see --help)")
    work = tempfile.mkdtemp(prefix="jaguar-probe-")
    index = os.path.join(work, "probe.jgi")
    shutil.copy(a.index, index)
    jpeg = open(a.query, "rb").read()
    rows = []

    def row(probe, result, ok):
        rows.append({"probe": probe, "result": result, "ok": bool(ok)})
        print(f"{'ok  ' if ok else 'FAIL'}  {probe}: {result}", flush=True)

    srv = Server(a.bin, index)
    if not srv.port:
        raise SystemExit("probe: the server did not start:\n" + srv.text())
    port, pid = srv.port, srv.proc.pid
    base = rss_mb(pid)
    normal, status, _ = timed_query(port, jpeg)
    row("a normal recognition", f"{status} in {normal:.2f} s, peak RSS {base:.0f} MB", status == 200)

    # Memory per request.
    big = huge_header_jpeg(jpeg)
    before = rss_mb(pid)
    t = time.monotonic()
    status, _ = request(port, "POST", "/v1/recognize", big, {"Content-Type": "image/jpeg"})
    row(f"a {len(big) // 1024} KB JPEG whose header says 4096x4096",
        f"{status} after {time.monotonic() - t:.2f} s; peak RSS +{rss_mb(pid) - before:.0f} MB",
        status in (200, 400, 422) and rss_mb(pid) - before <= RSS_BOUND_MB)
    before = rss_mb(pid)
    results = []
    threads = [threading.Thread(target=lambda: results.append(request(port, "POST", "/v1/recognize", big,
                                                                      {"Content-Type": "image/jpeg"})[0]))
               for _ in range(2)]
    for th in threads:
        th.start()
    time.sleep(0.05)
    delay, status, _ = timed_query(port, jpeg)
    for th in threads:
        th.join()
    row("two of them at once, and a normal query meanwhile",
        f"{results}; peak RSS +{rss_mb(pid) - before:.0f} MB; the normal query {status} in {delay:.2f} s",
        rss_mb(pid) - before <= RSS_BOUND_MB and status == 200)

    # A chunked body of 300 MB.
    before = rss_mb(pid)
    s = connect(port)
    s.sendall(b"POST /v1/recognize HTTP/1.1\r\nHost: p\r\nContent-Type: image/jpeg\r\nTransfer-Encoding: chunked\r\n\r\n")
    sent, status = send_until_answered(s, b"100000\r\n" + b"\xff" * 0x100000 + b"\r\n", 300 << 20)
    s.close()
    row("a chunked body of 300 MB", f"{status} after {sent >> 20} MB sent; peak RSS +{rss_mb(pid) - before:.0f} MB",
        status == 413 and sent < 300 << 20 and rss_mb(pid) - before <= RSS_BOUND_MB)

    # A gzip body inflating to 1 GB.
    z = zlib.compressobj(9, zlib.DEFLATED, 31)
    zeros = b"\0" * (1 << 20)
    bomb = b"".join(z.compress(zeros) for _ in range(1024)) + z.flush()
    before = rss_mb(pid)
    status, _ = request(port, "POST", "/v1/recognize", bomb, {"Content-Type": "image/jpeg", "Content-Encoding": "gzip"})
    row(f"a gzip body of {len(bomb) // 1024} KB inflating to 1 GB",
        f"{status}; peak RSS +{rss_mb(pid) - before:.0f} MB", status == 415 and rss_mb(pid) - before <= RSS_BOUND_MB)

    # 1,000,000 headers.
    s = connect(port)
    s.sendall(b"GET /healthz HTTP/1.1\r\nHost: p\r\n")
    line = b"X-Probe: 1\r\n"
    sent, status = send_until_answered(s, line * 1000, len(line) * 1_000_000)
    s.close()
    sent //= len(line)
    row("1,000,000 request headers", f"{status} after {sent:,} headers sent", status == 431 and sent < 1_000_000)

    # Framing that proxies disagree on.
    for name, head in (("two Content-Length headers", "Content-Length: 4\r\nContent-Length: 4\r\n"),
                       ("Content-Length with chunked", "Content-Length: 4\r\nTransfer-Encoding: chunked\r\n")):
        s = connect(port)
        s.sendall(f"POST /v1/recognize HTTP/1.1\r\nHost: p\r\n{head}\r\n4\r\nabcd\r\n0\r\n\r\n".encode())
        status, _ = read_response(s, 5)
        s.close()
        row(name, f"{status}", status == 400)

    # Slow and idle clients.
    slow = [connect(port) for _ in range(22)]
    for c in slow:
        c.sendall(b"POST /v1/recognize HTTP/1.1\r\n")
    stop = threading.Event()

    def drip():
        while not stop.wait(2.0):
            for c in slow:
                try:
                    c.sendall(b"X")
                except OSError:
                    pass
    dripper = threading.Thread(target=drip)
    dripper.start()
    worst = max(timed_query(port, jpeg)[0] for _ in range(5))
    stop.set()
    dripper.join()
    row("22 sockets sending one header byte every 2 s", f"a normal recognition's worst of 5: {worst:.2f} s",
        worst - normal <= DELAY_BOUND_S)
    idle = [connect(port) for _ in range(200)]
    worst = max(timed_query(port, jpeg)[0] for _ in range(5))
    row("200 idle sockets", f"a normal recognition's worst of 5: {worst:.2f} s", worst - normal <= DELAY_BOUND_S)
    for c in slow + idle:
        c.close()

    # Bad bytes in paths and ids.
    status, body = request(port, "GET", "/v1/images/%ff%fe")
    row("GET /v1/images/%ff%fe", f"{status} {body[:60]!r}", status == 404)
    status, body = add(port, b"\xff\xfe", jpeg)
    listed, _ = request(port, "GET", "/v1/images")
    row("add with an id that is not UTF-8", f"{status}; then GET /v1/images {listed}", status == 400 and listed == 200)

    # Two servers: one port, one index.
    other = Server(a.bin, index, ["--port", str(port)], token=False)
    other.proc.wait(timeout=60)
    text = other.text()
    row("a second server on the same port", f"exit {other.proc.returncode}: {text.strip().splitlines()[-1][:90]}",
        other.proc.returncode != 0 and "cannot listen" in text)
    other.stop()
    other = Server(a.bin, index)
    other.proc.wait(timeout=60)
    text = other.text()
    row("a second server with updates on the same index",
        f"exit {other.proc.returncode}: {text.strip().splitlines()[-1][:90]}",
        other.proc.returncode != 0 and "is being updated by" in text)
    other.stop()
    offline = subprocess.run([os.path.join(a.bin, "index_builder/jaguar-index"), "add", index, a.query],
                             capture_output=True, text=True)
    status, _ = add(port, b"after-offline", jpeg)
    ids = [i["id"] for i in json.loads(request(port, "GET", "/v1/images")[1])["images"]]
    row("jaguar-index add while the server runs, then a server add",
        f"offline exit {offline.returncode} ({offline.stderr.strip()[-70:]}); server add {status}",
        offline.returncode != 0 and status == 201 and "after-offline" in ids)

    # kill -9 during adds: nothing acknowledged is lost, no temp file survives a restart.
    acknowledged = []

    def adder():
        for i in range(40):
            st, _ = add(port, f"crash-{i}".encode(), jpeg)
            if st == 201:
                acknowledged.append(f"crash-{i}")
            elif st is None:
                return
    th = threading.Thread(target=adder)
    th.start()
    time.sleep(1.5)
    srv.proc.send_signal(signal.SIGKILL)
    srv.proc.wait()
    th.join()
    stale = os.path.join(work, ".probe.jgi.tmp.99999")
    open(stale, "w").write("a crashed writer's half file")
    srv.stop()
    srv = Server(a.bin, index)
    port, pid = srv.port, srv.proc.pid
    ids = set(i["id"] for i in json.loads(request(port, "GET", "/v1/images")[1])["images"])
    lost = [i for i in acknowledged if i not in ids]
    temps = glob.glob(os.path.join(work, ".probe.jgi.tmp.*"))
    row("kill -9 during adds, then a restart",
        f"{len(acknowledged)} acknowledged, {len(lost)} lost; temp files after the restart: {len(temps)}",
        not lost and not temps)

    # SIGTERM with two uploads in flight.
    uploads = []
    for _ in range(2):
        c = connect(port)
        c.sendall(b"POST /v1/recognize HTTP/1.1\r\nHost: p\r\nContent-Type: image/jpeg\r\nContent-Length: 4000000\r\n\r\n"
                  + b"\xff" * 100000)
        uploads.append(c)
    t = time.monotonic()
    srv.proc.send_signal(signal.SIGTERM)
    srv.proc.wait(timeout=120)
    took = time.monotonic() - t
    row("SIGTERM with two large uploads in flight", f"exit {srv.proc.returncode} after {took:.1f} s (grace 10 s)",
        srv.proc.returncode == 0 and took <= 12)
    for c in uploads:
        c.close()
    srv.stop()
    shutil.rmtree(work)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    failed = [r for r in rows if not r["ok"]]
    print(f"{len(rows) - len(failed)}/{len(rows)} probes within their bounds")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
