#!/usr/bin/env bash
# The Python example client against a live graspd: installs grpcio and
# grpcio-tools from PyPI into a throw-away venv, generates the stubs from
# proto/, starts `graspd serve` on a free port and runs the client, which
# must get a grasp for its synthetic bottle. Then the same over TLS with a
# robot token (a throw-away CA from `cargo run --example test_pki`): the
# right token gets a grasp, a wrong one UNAUTHENTICATED, and `graspd load`
# runs through the same TLS + token server.
#   usage: examples/python/ci_test.sh PATH/TO/graspd
set -euo pipefail
cd "$(dirname "$0")/../.."
graspd=${1:?usage: $0 PATH/TO/graspd}
. .ci/serve.sh   # $work, and the EXIT trap that stops graspd and removes it

python3 -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet --disable-pip-version-check -r examples/python/requirements.txt
mkdir "$work/gen"
"$work/venv/bin/python" -m grpc_tools.protoc -I proto \
  --python_out="$work/gen" --grpc_python_out="$work/gen" proto/grasp/v1/planner.proto

start_serve "$graspd" "$work"

PYTHONPATH="$work/gen" "$work/venv/bin/python" examples/python/graspd_client.py \
  --addr "http://$addr/" --expect grasp
PYTHONPATH="$work/gen" "$work/venv/bin/python" examples/python/graspd_client.py \
  --addr "http://$addr/" --last-view --expect grasp

stop_serve

# TLS and a per-robot bearer token.
cargo run --locked --quiet --example test_pki -- "$work/pki" > /dev/null
token=ci-robot-token
printf %s "$token" > "$work/token"
cat > "$work/tls.toml" <<EOF
[tls]
cert = "$work/pki/server.pem"
key = "$work/pki/server.key"

[[robots]]
id = "ur5"
urdf = "builtin:ur5"
flange_from_sensor = { position = [0.0, 0.0, 0.1], orientation = [0.0, 0.0, 0.0, 1.0] }
token_sha256 = "$(printf %s "$token" | sha256sum | cut -d' ' -f1)"
EOF
start_serve "$graspd" "$work" --config "$work/tls.toml"
PYTHONPATH="$work/gen" "$work/venv/bin/python" examples/python/graspd_client.py \
  --addr "https://$addr" --tls-ca "$work/pki/ca.pem" --token-file "$work/token" --expect grasp
if PYTHONPATH="$work/gen" "$work/venv/bin/python" examples/python/graspd_client.py \
  --addr "https://$addr" --tls-ca "$work/pki/ca.pem" --token wrong 2> "$work/refused"; then
  echo "a wrong token was not refused" >&2; exit 1
fi
grep -q "UNAUTHENTICATED" "$work/refused" || { cat "$work/refused" >&2; exit 1; }
"$graspd" load --addr "https://$addr" --tls-ca "$work/pki/ca.pem" --token-file "$work/token" \
  --robots ur5 --concurrency 2 --duration 2 --json > "$work/load.json"
python3 - "$work/load.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
assert r["ok"] > 0 and not r["errors"], r
print(f"graspd load over TLS with a token: {r['ok']} answered, 0 errors")
PY
