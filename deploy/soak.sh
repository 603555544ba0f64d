#!/usr/bin/env bash
# Soak: a `graspd serve` on a free loopback port under `graspd load` at a
# fixed open-loop rate for SECONDS, its resident memory and open
# descriptors sampled every STEP seconds. Passes when, after the first
# fifth (warm-up), resident memory stays within 10 % of its value then and
# the descriptor count does not grow, every answer matched its request, and
# nothing but overload refusals came back.
#   usage: deploy/soak.sh PATH/TO/graspd SECONDS RATE [STEP]
#   by hand: deploy/soak.sh target/release/graspd 600 200 10   (docs/service.md)
set -euo pipefail
cd "$(dirname "$0")/.."
graspd=${1:?usage: $0 PATH/TO/graspd SECONDS RATE [STEP]}
seconds=${2:?seconds}
rate=${3:?rate}
step=${4:-$(( seconds >= 100 ? 10 : 1 ))}
. .ci/serve.sh   # $work, and the EXIT trap that stops graspd and removes it
start_serve "$graspd" "$work"
"$graspd" load --addr "$addr" --rate "$rate" --duration "$seconds" --json > "$work/load.json" &
load=$!
: > "$work/samples"
for _ in $(seq $(( seconds / step ))); do
  sleep "$step"
  rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$server/status")
  fds=$(ls "/proc/$server/fd" | wc -l)
  echo "$rss $fds" >> "$work/samples"
done
wait "$load"
python3 - "$work/samples" "$work/load.json" "$seconds" "$rate" <<'PY'
import json, sys
samples = [tuple(map(int, l.split())) for l in open(sys.argv[1]) if l.strip()]
r = json.load(open(sys.argv[2]))
seconds, rate = float(sys.argv[3]), float(sys.argv[4])
warm = samples[max(0, len(samples) // 5 - 1)]
last = samples[-1]
peak_rss = max(s[0] for s in samples[len(samples) // 5:])
print(f"soak: {seconds:.0f} s at {rate:g} req/s; {r['ok']} answered, errors {r['errors']}, "
      f"mismatched {r['mismatched']}; p50 {r['p50_ms']:.1f} ms, p99 {r['p99_ms']:.1f} ms")
print(f"resident memory after warm-up {warm[0]} KiB, at the end {last[0]} KiB, peak {peak_rss} KiB "
      f"({100 * (peak_rss - warm[0]) / warm[0]:+.1f} %); descriptors {warm[1]} -> {last[1]}")
bad = []
if peak_rss > 1.1 * warm[0]:
    bad.append("resident memory grew by more than 10 % after warm-up")
if last[1] > warm[1] + 2:
    bad.append("descriptors grew")
if r["mismatched"] or any(k not in ("RESOURCE_EXHAUSTED",) for k in r["errors"]):
    bad.append("answers other than plans and overload refusals")
if r["ok"] == 0:
    bad.append("nothing answered")
if bad:
    sys.exit("soak FAILED: " + "; ".join(bad))
print("soak: passed")
PY
