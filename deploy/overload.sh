#!/usr/bin/env bash
# Overload, open loop: a `graspd serve` (default config, one planner thread
# per core) on a free loopback port; its capacity measured closed loop (8
# callers, SECONDS), then FACTOR times that rate sent open loop for SECONDS.
# Prints goodput against capacity, refusal latency as the client saw it
# (from each request's intended send time) and as the server spent it
# (`graspd_request_duration_seconds{outcome="refused"}`), and fails when an
# answer did not match its request, a request went unanswered, or an
# error other than overload came back. Timings are printed, not asserted.
#   usage: deploy/overload.sh PATH/TO/graspd [FACTOR] [SECONDS]
#   by hand: deploy/overload.sh target/release/graspd 3 10   (docs/service.md)
set -euo pipefail
cd "$(dirname "$0")/.."
graspd=${1:?usage: $0 PATH/TO/graspd [FACTOR] [SECONDS]}
factor=${2:-3}
seconds=${3:-10}
. .ci/serve.sh   # $work, and the EXIT trap that stops graspd and removes it
GRASPD_WORKERS=0 start_serve "$graspd" "$work"
"$graspd" load --addr "$addr" --concurrency 8 --duration "$seconds" --json > "$work/capacity.json"
rate=$(python3 -c "import json; print(round($factor * json.load(open('$work/capacity.json'))['achieved_rate_per_s']))")
"$graspd" load --addr "$addr" --rate "$rate" --duration "$seconds" --json > "$work/overload.json"
python3 -c "import urllib.request,sys; sys.stdout.write(urllib.request.urlopen('http://$addr/metrics').read().decode())" > "$work/metrics"
python3 - "$work/capacity.json" "$work/overload.json" "$work/metrics" "$factor" <<'PY'
import json, re, sys
cap = json.load(open(sys.argv[1]))
r = json.load(open(sys.argv[2]))
factor = float(sys.argv[4])
buckets = []
for line in open(sys.argv[3]):
    m = re.match(r'graspd_request_duration_seconds_bucket\{outcome="refused",robot="[^"]*",stage="total",le="([^"]+)"\} (\d+)', line)
    if m:
        buckets.append((float(m[1]) if m[1] != "+Inf" else float("inf"), int(m[2])))
refused = sum(n for code, n in r.get("errors", {}).items() if code == "RESOURCE_EXHAUSTED")
server_p99 = next((le for le, n in buckets if buckets and n >= 0.99 * buckets[-1][1]), float("nan"))
capacity = cap["achieved_rate_per_s"]
goodput = r["ok"] / r["duration_s"]
lost = r["requests"] - r["ok"] - sum(r.get("errors", {}).values())
print(f"overload: capacity {capacity:.0f} plans/s (closed loop, 8 callers, p99 {cap['p99_ms']:.1f} ms); "
      f"sent {r['requests']} at {factor:g}x = {r['requests'] / r['duration_s']:.0f} req/s open loop")
print(f"overload: goodput {goodput:.0f} plans/s = {100 * goodput / capacity:.0f} % of capacity (answered p99 {r['p99_ms']:.1f} ms); "
      f"refused {refused}: p50 {r['refused_p50_ms']:.2f} ms, p99 {r['refused_p99_ms']:.2f} ms at the client, "
      f"p99 <= {1e3 * server_p99:.2f} ms in the server; mismatched {r['mismatched']}, unanswered {lost}")
bad = []
if r["mismatched"]:
    bad.append(f"{r['mismatched']} answers did not match their requests")
if lost:
    bad.append(f"{lost} requests were not answered")
other = {c: n for c, n in r.get("errors", {}).items() if c != "RESOURCE_EXHAUSTED"}
if other:
    bad.append(f"errors other than overload: {other}")
if bad:
    sys.exit("overload: " + "; ".join(bad))
PY
