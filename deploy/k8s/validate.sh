#!/usr/bin/env bash
# Renders the kustomize base and the example overlay (kubectl kustomize,
# offline) and validates every resource against the Kubernetes 1.32 schemas
# (kubernetes-validate from PyPI, strict: unknown fields are errors), then
# checks that the validator does refuse a broken Deployment.
#   usage: deploy/k8s/validate.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python3 -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet --disable-pip-version-check kubernetes-validate==1.37.0
validate() { "$work/venv/bin/kubernetes-validate" --strict --quiet -k 1.32.0 "$@"; }
for dir in deploy/k8s/base deploy/k8s/overlays/example; do
  out="$work/$(basename "$dir").yaml"
  kubectl kustomize "$dir" > "$out"
  validate "$out"
  echo "k8s: $dir: $(grep -c '^kind:' "$out") resources valid"
done
grep -q 'image: registry.example.com/graspd:0.1.0' "$work/example.yaml"
# The validator must fail on a field Kubernetes does not have.
sed 's/terminationGracePeriodSeconds:/terminationGraceSeconds:/' "$work/example.yaml" > "$work/broken.yaml"
if validate "$work/broken.yaml" > /dev/null 2>&1; then
  echo "k8s: kubernetes-validate accepted a broken Deployment" >&2
  exit 1
fi
# Compose: well-formed, three replicas and the balancer on the shipped
# haproxy.cfg (not run here: these machines have no compose engine).
"$work/venv/bin/python" - deploy/compose.yaml <<'PY'
import sys, yaml
c = yaml.safe_load(open(sys.argv[1]))
s = c["services"]
assert {"graspd-1", "graspd-2", "graspd-3", "balancer", "prometheus"} <= set(s), s.keys()
assert any("haproxy/haproxy.cfg" in v for v in s["balancer"]["volumes"])
assert s["graspd-2"]["stop_signal"] == "SIGTERM"
print("compose: deploy/compose.yaml well-formed")
PY
echo "k8s: all checks passed"
