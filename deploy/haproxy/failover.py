"""Three graspd replicas behind HAProxy (deploy/haproxy/haproxy.cfg), on
loopback: `graspd load` through the balancer; requests must spread over the
replicas (their /metrics counts); then one replica is killed (SIGKILL) under
load and restarted on its port: the failed requests are counted, and the
time the balancer takes to eject it and to take it back is measured from
its stats socket.

  usage: python3 deploy/haproxy/failover.py PATH/TO/graspd [RATE]
RATE is the failover load in requests/s (default 40; the spread runs at
1.5 times it); a debug build plans ten times slower: use 6.
"""
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

GRASPD = os.path.abspath(sys.argv[1]) if len(sys.argv) > 1 else sys.exit(__doc__)
RATE = float(sys.argv[2]) if len(sys.argv) > 2 else 40.0
CFG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "haproxy.cfg")


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def start_replica(port):
    p = subprocess.Popen(
        [GRASPD, "serve", "--listen", f"127.0.0.1:{port}", "--workers", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    line = p.stdout.readline()
    if not line.startswith("graspd listening on"):
        sys.exit(f"replica on {port} did not start: {line!r}")
    return p


def completed(port):
    """The replica's completed plans, from /metrics."""
    text = urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=2).read().decode()
    m = re.search(r'^graspd_jobs_total\{end="completed"\} (\d+)', text, re.M)
    return int(m.group(1)) if m else 0


def server_status(stats, name):
    s = socket.socket(socket.AF_UNIX)
    s.connect(stats)
    s.sendall(b"show stat\n")
    data = b""
    while chunk := s.recv(65536):
        data += chunk
    s.close()
    for row in data.decode().splitlines():
        f = row.split(",")
        if len(f) > 17 and f[0] == "graspd" and f[1] == name:
            return f[17]
    return "?"


def load(addr, rate, seconds):
    out = subprocess.run(
        [GRASPD, "load", "--addr", addr, "--rate", str(rate), "--duration", str(seconds), "--json"],
        capture_output=True, text=True, timeout=seconds + 60)
    if out.returncode != 0:
        sys.exit(f"graspd load failed: {out.stderr}")
    return json.loads(out.stdout)


def wait_for(pred, limit_s):
    start = time.monotonic()
    while time.monotonic() - start < limit_s:
        if pred():
            return time.monotonic() - start
        time.sleep(0.02)
    return None


def main():
    work = tempfile.mkdtemp()
    ports = [free_port() for _ in range(3)]
    lb_port = free_port()
    stats = os.path.join(work, "haproxy.sock")
    replicas = [start_replica(p) for p in ports]
    env = dict(os.environ, GRASPD_LB_LISTEN=f"127.0.0.1:{lb_port}", GRASPD_LB_STATS=stats,
               **{f"GRASPD_{k + 1}": f"127.0.0.1:{p}" for k, p in enumerate(ports)})
    lb = subprocess.Popen(["haproxy", "-f", CFG, "-db"], env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        if wait_for(lambda: os.path.exists(stats) and all(
                server_status(stats, f"g{k}") == "UP" for k in (1, 2, 3)), 10) is None:
            sys.exit("haproxy did not see three replicas UP")
        addr = f"127.0.0.1:{lb_port}"

        # Spread: every replica takes a share of one client's requests.
        before = [completed(p) for p in ports]
        r = load(addr, 1.5 * RATE, 5)
        shares = [completed(p) - b for p, b in zip(ports, before)]
        total = sum(shares)
        print(f"spread: {r['ok']}/{r['requests']} ok through the balancer, p50 {r['p50_ms']:.1f} ms,"
              f" p99 {r['p99_ms']:.1f} ms; per replica {shares}"
              f" ({', '.join(f'{100 * s / max(total, 1):.0f} %' for s in shares)})")
        if r["ok"] != r["requests"] or min(shares) < total / 6:
            sys.exit("requests did not spread over the three replicas")

        # Failover: kill g2 under load, restart it, count what failed.
        result = {}
        t = threading.Thread(target=lambda: result.update(load(addr, RATE, 12)))
        t.start()
        time.sleep(3)
        replicas[1].kill()
        killed = time.monotonic()
        eject = wait_for(lambda: server_status(stats, "g2") != "UP", 10)
        time.sleep(max(0.0, 4 - (time.monotonic() - killed)))
        replicas[1].wait()
        replicas[1] = start_replica(ports[1])
        restarted = time.monotonic()
        rejoin = wait_for(lambda: server_status(stats, "g2") == "UP", 10)
        t.join()
        errors = sum(result["errors"].values())
        after = completed(ports[1])
        print(f"failover: g2 killed at 3 s, restarted 4 s later; {result['ok']}/{result['requests']} ok,"
              f" {errors} failed {result['errors']}; ejected after {eject:.2f} s,"
              f" back after {rejoin:.2f} s, then served {after} requests")
        if eject is None or rejoin is None:
            sys.exit("the balancer did not eject or take back the replica")
        if errors > 5:
            sys.exit(f"{errors} requests failed: more than were in flight on the killed replica")
        if after == 0:
            sys.exit("the restarted replica got no requests")
        # The same without a proxy: graspd load balancing over the three
        # addresses itself, g3 killed and restarted.
        direct = ",".join(f"127.0.0.1:{p}" for p in ports)
        before = [completed(p) for p in ports]
        result = {}
        t = threading.Thread(target=lambda: result.update(load(direct, RATE, 12)))
        t.start()
        time.sleep(3)
        replicas[2].kill()
        replicas[2].wait()
        time.sleep(4)
        replicas[2] = start_replica(ports[2])
        t.join()
        errors = sum(result["errors"].values())
        shares = [completed(p) - b for p, b in zip(ports[:2], before[:2])] + [completed(ports[2])]
        print(f"client-side: {result['ok']}/{result['requests']} ok, {errors} failed {result['errors']};"
              f" per replica {shares} (g3 killed at 3 s, restarted 4 s later)")
        if errors > 5 or min(shares[:2]) == 0:
            sys.exit("client-side balancing lost requests or did not spread")
        print("haproxy: all checks passed")
    finally:
        lb.terminate()
        for p in replicas:
            p.terminate()
        for p in replicas + [lb]:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


if __name__ == "__main__":
    main()
