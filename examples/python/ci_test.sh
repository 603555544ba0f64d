#!/usr/bin/env bash
# The Python example client against a live graspd: installs grpcio and
# grpcio-tools from PyPI into a throw-away venv, generates the stubs from
# proto/, starts `graspd serve` on a free port and runs the client, which
# must get a grasp for its synthetic bottle.
#   usage: examples/python/ci_test.sh PATH/TO/graspd
set -euo pipefail
cd "$(dirname "$0")/../.."
graspd=${1:?usage: $0 PATH/TO/graspd}
work=$(mktemp -d)
server=""
cleanup() {
  if [ -n "$server" ]; then kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; fi
  rm -rf "$work"
}
trap cleanup EXIT

python3 -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet --disable-pip-version-check -r examples/python/requirements.txt
mkdir "$work/gen"
"$work/venv/bin/python" -m grpc_tools.protoc -I proto \
  --python_out="$work/gen" --grpc_python_out="$work/gen" proto/grasp/v1/planner.proto

"$graspd" serve --listen 127.0.0.1:0 --workers 1 > "$work/serve.out" 2> "$work/serve.err" &
server=$!
addr=""
for _ in $(seq 200); do
  addr=$(sed -n 's/^graspd listening on //p' "$work/serve.out")
  [ -n "$addr" ] && break
  kill -0 "$server" 2>/dev/null || { cat "$work/serve.err" >&2; exit 1; }
  sleep 0.05
done
[ -n "$addr" ] || { echo "graspd serve printed no address" >&2; exit 1; }

PYTHONPATH="$work/gen" "$work/venv/bin/python" examples/python/graspd_client.py \
  --addr "http://$addr/" --expect grasp
