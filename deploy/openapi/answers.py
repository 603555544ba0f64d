"""Real answers checked against graspd's own OpenAPI document.

schemathesis (check.sh) generates requests from the document, and almost
none of them is a cloud the planner can plan on; this sends ones that are
(a grasp, a next view, no object) and ones that fail in known ways, and
validates every answer's status, headers and body against what the
document says for that operation and status.

    usage: answers.py BASE_URL REQUEST_DIR
"""
import base64
import json
import struct
import sys
import urllib.error
import urllib.request

import jsonschema_rs


def send(base, path, body=None, headers=None, method=None):
    req = urllib.request.Request(base + path, data=body, headers=headers or {}, method=method)
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def table_only():
    """A flat table 0.6 m under a camera looking straight down: no object."""
    w, h, step = 64, 48, 0.01
    data = b"".join(
        struct.pack("<hhh", int((i - w / 2) * step * 1000), int((j - h / 2) * step * 1000), 600)
        for j in range(h)
        for i in range(w)
    )
    return {
        "robot_id": "ur5",
        "request_id": "table-only",
        "quantized": {
            "width": w,
            "height": h,
            "scale_m": 0.001,
            "origin": {"x": 0, "y": 0, "z": 0},
            "data": base64.b64encode(data).decode(),
        },
        "world_from_sensor": {
            "position": {"x": 0.4, "y": 0.0, "z": 0.6},
            "orientation": {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0},
        },
    }


def main():
    base, requests = sys.argv[1].rstrip("/"), sys.argv[2]
    status, _, body = send(base, "/openapi.json")
    assert status == 200, status
    doc = json.loads(body)
    json_headers = {"content-type": "application/json"}

    def load(name):
        with open(f"{requests}/{name}.json", "rb") as f:
            return f.read()

    bottle = load("bottle")
    wrong_robot = json.loads(bottle)
    wrong_robot["robot_id"] = "no-such-robot"
    cases = [
        # (what, method, path, body, headers, status, outcome)
        ("a grasp", "post", "/v1/plan", bottle, json_headers, 200, "grasp"),
        ("a next view", "post", "/v1/plan", load("milk"), json_headers, 200, "next_view"),
        ("no object", "post", "/v1/plan", json.dumps(table_only()).encode(), json_headers, 200, "no_object"),
        ("an unknown robot", "post", "/v1/plan", json.dumps(wrong_robot).encode(), json_headers, 404, None),
        ("an unknown field", "post", "/v1/plan", b'{"robot": "ur5"}', json_headers, 400, None),
        ("not JSON", "post", "/v1/plan", b"{", json_headers, 400, None),
        ("a bad deadline", "post", "/v1/plan", bottle, {**json_headers, "x-timeout-ms": "soon"}, 400, None),
        ("a passed deadline", "post", "/v1/plan", bottle, {**json_headers, "x-timeout-ms": "0"}, 504, None),
        ("the robots", "get", "/v1/robots", None, {}, 200, None),
        ("the document", "get", "/openapi.json", None, {}, 200, None),
    ]
    for what, method, path, body, headers, want, outcome in cases:
        status, got_headers, raw = send(base, path, body, headers, method.upper())
        assert status == want, f"{what}: status {status}, expected {want}: {raw[:300]!r}"
        spec = doc["paths"][path][method]["responses"][str(status)]
        headers_lower = {k.lower(): v for k, v in got_headers.items()}
        for name in spec.get("headers", {}):
            assert name.lower() in headers_lower, f"{what}: documented header {name} missing"
        content_type = headers_lower.get("content-type", "").split(";")[0]
        assert content_type in spec["content"], f"{what}: {content_type} not documented"
        answer = json.loads(raw)
        schema = dict(doc, **spec["content"][content_type]["schema"])
        errors = [str(e) for e in jsonschema_rs.validator_for(schema).iter_errors(answer)]
        assert not errors, f"{what}: the answer does not conform: {errors[:3]}"
        if outcome is not None:
            assert answer["outcome"] == outcome, f"{what}: outcome {answer['outcome']}: {answer['reason']}"
        print(f"openapi: {what}: {status} conforms")


if __name__ == "__main__":
    main()
