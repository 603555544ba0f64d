#!/usr/bin/env bash
# The HTTP API against its own OpenAPI document, on a live graspd serve:
# the served /openapi.json is the one `graspd openapi` prints; real plans
# (a grasp, a next view, no object) and known errors conform to it
# (answers.py); and schemathesis (PyPI) generates requests from it —
# positive and negative, a bounded number per operation — and checks that
# no answer is a 5xx and every answer's status, headers, content type and
# body are the documented ones, and that schema-invalid input is refused.
#   usage: deploy/openapi/check.sh PATH/TO/graspd [MAX_EXAMPLES]
set -euo pipefail
cd "$(dirname "$0")/../.."
graspd=${1:?usage: $0 PATH/TO/graspd [MAX_EXAMPLES]}
examples=${2:-50}
. .ci/serve.sh   # $work, and the EXIT trap that stops graspd and removes it
python3 -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet --disable-pip-version-check -r deploy/openapi/requirements.txt
# A grasp (the synthetic bottle, 16-bit depth) and a next view (the shared
# milk carton, whose graspable run is shorter than the hand; quantized).
data=${GRASPD_DATA:-../shared/data}
"$graspd" call --synthetic bottle --encoding depth --print-request > "$work/bottle.json"
"$graspd" call "$data/clouds/milk.pcd" --world-from-sensor 0,0,0,0,0,0,1 \
  --encoding quantized --print-request > "$work/milk.json"
"$graspd" openapi > "$work/openapi.json"
start_serve "$graspd" "$work"
python3 -c "import urllib.request,sys; sys.stdout.write(urllib.request.urlopen('http://$addr/openapi.json').read().decode() + '\n')" > "$work/served.json"
cmp "$work/openapi.json" "$work/served.json" || { echo "openapi: the served document is not graspd openapi's" >&2; exit 1; }
"$work/venv/bin/python" deploy/openapi/answers.py "http://$addr" "$work"
# positive_data_acceptance is left out: a cloud can match the schema and
# still be refused (too few points, a table-less view), with a 400 that
# names the field.
(cd "$work" && "$work/venv/bin/st" run "http://$addr/openapi.json" \
  --checks not_a_server_error,status_code_conformance,content_type_conformance,response_headers_conformance,response_schema_conformance,negative_data_rejection \
  --max-examples "$examples" --workers 1 --request-timeout 30 --no-color > "$work/st.txt" 2>&1) \
  || { cat "$work/st.txt" >&2; echo "openapi: schemathesis found failures" >&2; exit 1; }
grep -E "generated|passed|failed" "$work/st.txt" | tail -3
echo "openapi: the document, real answers and schemathesis agree"
