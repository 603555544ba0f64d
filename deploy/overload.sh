#!/usr/bin/env bash
# Overload, open loop: a `graspd serve` (default config, one planner thread
# per core) on a free loopback port; in each of ROUNDS rounds its capacity is
# measured closed loop (8 callers, SECONDS), then FACTOR times that rate is
# sent open loop for SECONDS. Rounds alternate so that each overload run is
# compared with the capacity measured just before it: on a shared machine
# capacity itself drifts by a third between runs seconds apart.
# Prints, per round, goodput against capacity, refusal latency as the client
# saw it (from each request's intended send time) and as the server spent it
# (`graspd_request_duration_seconds{outcome="refused"}`), then the median
# round; fails when an answer did not match its request, a request went
# unanswered, or an error other than overload came back. Timings are
# printed, not asserted.
# GRASPD_PIN=1 runs the server (one planner thread) on core 0 and the load
# generator on core 1, so that the generator's own scheduling stays out of
# the server's figures and the server's out of the generator's.
#   usage: deploy/overload.sh PATH/TO/graspd [FACTOR] [SECONDS] [ROUNDS]
#   by hand: GRASPD_PIN=1 deploy/overload.sh target/release/graspd 3 5 5   (docs/service.md)
set -euo pipefail
cd "$(dirname "$0")/.."
graspd=${1:?usage: $0 PATH/TO/graspd [FACTOR] [SECONDS]}
factor=${2:-3}
seconds=${3:-10}
rounds=${4:-1}
. .ci/serve.sh   # $work, and the EXIT trap that stops graspd and removes it
serve_on=() load_on=() workers=0
if [ "${GRASPD_PIN:-0}" = 1 ]; then serve_on=(taskset -c 0) load_on=(taskset -c 1) workers=1; fi
GRASPD_SERVE_PREFIX="${serve_on[*]}" GRASPD_WORKERS=$workers start_serve "$graspd" "$work"
metrics() {
  python3 -c "import urllib.request,sys; sys.stdout.write(urllib.request.urlopen('http://$addr/metrics').read().decode())"
}
for round in $(seq "$rounds"); do
  "${load_on[@]}" "$graspd" load --addr "$addr" --concurrency 8 --duration "$seconds" --json > "$work/capacity.$round.json"
  rate=$(python3 -c "import json; print(round($factor * json.load(open('$work/capacity.$round.json'))['achieved_rate_per_s']))")
  metrics > "$work/metrics.before.$round"
  "${load_on[@]}" "$graspd" load --addr "$addr" --rate "$rate" --duration "$seconds" --json > "$work/overload.$round.json"
  metrics > "$work/metrics.$round"
done
python3 - "$work" "$rounds" "$factor" <<'PY'
import json, re, statistics, sys
work, rounds, factor = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])

def refused_buckets(path):
    out = {}
    for line in open(path):
        m = re.match(r'graspd_request_duration_seconds_bucket\{outcome="refused",robot="[^"]*",stage="total",le="([^"]+)"\} (\d+)', line)
        if m:
            le = float(m[1]) if m[1] != "+Inf" else float("inf")
            out[le] = out.get(le, 0) + int(m[2])
    return out

bad, shares, client_p99, server_p99s = [], [], [], []
for k in range(1, rounds + 1):
    cap = json.load(open(f"{work}/capacity.{k}.json"))
    r = json.load(open(f"{work}/overload.{k}.json"))
    before, after = refused_buckets(f"{work}/metrics.before.{k}"), refused_buckets(f"{work}/metrics.{k}")
    buckets = sorted((le, n - before.get(le, 0)) for le, n in after.items())
    total = buckets[-1][1] if buckets else 0
    server_p99 = next((le for le, n in buckets if total and n >= 0.99 * total), float("nan"))
    refused = sum(n for code, n in r.get("errors", {}).items() if code == "RESOURCE_EXHAUSTED")
    capacity = cap["achieved_rate_per_s"]
    goodput = r["ok"] / r["duration_s"]
    lost = r["requests"] - r["ok"] - sum(r.get("errors", {}).values())
    shares.append(goodput / capacity)
    client_p99.append(r["refused_p99_ms"])
    server_p99s.append(server_p99)
    print(f"overload {k}/{rounds}: capacity {capacity:.0f} plans/s (closed loop, 8 callers, p99 {cap['p99_ms']:.1f} ms); "
          f"sent {r['requests']} at {factor:g}x = {r['requests'] / r['duration_s']:.0f} req/s open loop")
    print(f"overload {k}/{rounds}: goodput {goodput:.0f} plans/s = {100 * goodput / capacity:.0f} % of capacity (answered p99 {r['p99_ms']:.1f} ms); "
          f"refused {refused}: p50 {r['refused_p50_ms']:.2f} ms, p99 {r['refused_p99_ms']:.2f} ms at the client, "
          f"p99 <= {1e3 * server_p99:.2f} ms in the server; mismatched {r['mismatched']}, unanswered {lost}")
    if r["mismatched"]:
        bad.append(f"round {k}: {r['mismatched']} answers did not match their requests")
    if lost:
        bad.append(f"round {k}: {lost} requests were not answered")
    other = {c: n for c, n in r.get("errors", {}).items() if c != "RESOURCE_EXHAUSTED"}
    if other:
        bad.append(f"round {k}: errors other than overload: {other}")
print(f"overload: median of {rounds} round(s): goodput {100 * statistics.median(shares):.0f} % of capacity "
      f"(rounds {min(shares) * 100:.0f}-{max(shares) * 100:.0f} %), refused p99 {statistics.median(client_p99):.2f} ms at the client "
      f"(rounds {min(client_p99):.2f}-{max(client_p99):.2f}), <= {1e3 * max(server_p99s):.2f} ms in the server")
if bad:
    sys.exit("overload: " + "; ".join(bad))
PY
