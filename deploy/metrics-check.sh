#!/usr/bin/env bash
# graspd's /metrics on a live server, checked by Prometheus' own promtool
# (Debian's `prometheus` package): a plan over gRPC, one over HTTP, one for
# an unknown robot, then `promtool check metrics` on the scrape, and the
# series an operator alerts on must be there.
#   usage: deploy/metrics-check.sh PATH/TO/graspd
set -euo pipefail
cd "$(dirname "$0")/.."
graspd=${1:?usage: $0 PATH/TO/graspd}
if ! command -v promtool > /dev/null; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq prometheus > /dev/null
fi
. .ci/serve.sh   # $work, and the EXIT trap that stops graspd and removes it
start_serve "$graspd" "$work"
"$graspd" call --addr "$addr" --synthetic bottle > /dev/null 2>&1
"$graspd" call --addr "$addr" --synthetic can --http > /dev/null 2>&1
"$graspd" call --addr "$addr" --synthetic can --robot no-such-robot > /dev/null 2>&1 || true
python3 -c "import urllib.request,sys; sys.stdout.write(urllib.request.urlopen('http://$addr/metrics').read().decode())" > "$work/scrape"
promtool check metrics < "$work/scrape"
for series in \
  'graspd_requests_total{code="Ok",robot="ur5",transport="grpc"} 1' \
  'graspd_requests_total{code="Ok",robot="ur5",transport="http"} 1' \
  'graspd_requests_total{code="NotFound",robot="unknown",transport="grpc"} 1' \
  'graspd_request_duration_seconds_count{outcome="grasp",robot="ur5",stage="total"} 2' \
  'graspd_cloud_bytes_received_total{encoding="quantized"}' \
  'graspd_jobs_total{end="completed"} 2' \
  'graspd_workers 1'; do
  grep -qF "$series" "$work/scrape" || { cat "$work/scrape" >&2; echo "missing: $series" >&2; exit 1; }
done
echo "metrics: promtool check metrics passed; $(grep -c '^graspd_' "$work/scrape") series"
