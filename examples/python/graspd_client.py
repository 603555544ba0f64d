#!/usr/bin/env python3
"""Calling graspd from a robot PC, in Python: one view in, one answer out.

Generate the stubs from graspd's proto first (grpcio-tools, no system protoc):

    python -m grpc_tools.protoc -I proto --python_out=gen --grpc_python_out=gen \
        proto/grasp/v1/planner.proto
    PYTHONPATH=gen python examples/python/graspd_client.py --addr 127.0.0.1:50051

What a robot sends:
  * the depth image from the wrist camera: 16-bit millimetres (sensor_msgs/Image
    "16UC1"), the smallest encoding that keeps 1 mm, with the camera's K;
  * where the camera was: the arm's joint angles (graspd does the forward
    kinematics with the robot's URDF and hand-eye calibration), or the sensor
    pose world_from_sensor directly.

Without --depth this renders a synthetic view (a 7 cm bottle on a table, seen
by a 320x240 depth camera from a known pose) so that it runs anywhere. With
--depth FILE.pgm (binary 16-bit PGM, depth in mm) and --k and --joints it
sends a real frame. Every pose in the answer is in the robot's base frame
("world"); quaternions are (x, y, z, w).
"""

import argparse
import array
import math
import sys

import grpc
from grasp.v1 import planner_pb2 as pb
from grasp.v1 import planner_pb2_grpc as pb_grpc


# --- a synthetic view -------------------------------------------------------

def look_at(eye, target):
    """world_from_sensor rotation (columns x right, y down, z forward) of a
    camera at `eye` looking at `target` with world z up."""
    z = [t - e for t, e in zip(target, eye)]
    n = math.sqrt(sum(c * c for c in z))
    z = [c / n for c in z]
    up = (0.0, 0.0, 1.0)
    x = [z[1] * up[2] - z[2] * up[1], z[2] * up[0] - z[0] * up[2], z[0] * up[1] - z[1] * up[0]]
    n = math.sqrt(sum(c * c for c in x))
    x = [c / n for c in x]
    y = [z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]]
    return [[x[i], y[i], z[i]] for i in range(3)]  # rows of R


def quaternion(r):
    """(x, y, z, w) of a rotation matrix given as rows."""
    t = r[0][0] + r[1][1] + r[2][2]
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        return ((r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s, s / 4)
    i = max(range(3), key=lambda k: r[k][k])
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(1.0 + r[i][i] - r[j][j] - r[k][k])
    q = [0.0, 0.0, 0.0, (r[k][j] - r[j][k]) / s]
    q[i] = s / 4
    q[j] = (r[j][i] + r[i][j]) / s
    q[k] = (r[k][i] + r[i][k]) / s
    return tuple(q)


def render_bottle(width=320, height=240, f=285.0):
    """Depth [mm] of a cylinder (r 3.5 cm, 20 cm tall) standing at (0.5, 0)
    on a table (z = 0), seen from 0.6 m away and 45 degrees up."""
    centre, radius, tall = (0.5, 0.0), 0.035, 0.20
    target = (centre[0], centre[1], tall / 2)
    eye = (target[0] - 0.6 * math.cos(math.pi / 4), 0.0, target[2] + 0.6 * math.sin(math.pi / 4))
    r = look_at(eye, target)
    cx, cy = (width - 1) / 2, (height - 1) / 2
    depth = array.array("H", bytes(2 * width * height))
    for v in range(height):
        for u in range(width):
            ray = ((u - cx) / f, (v - cy) / f, 1.0)  # camera frame, z = 1
            d = [sum(r[i][k] * ray[k] for k in range(3)) for i in range(3)]
            best = math.inf
            # The cylinder's side: |(eye + t d)_xy - centre| = radius.
            ox, oy = eye[0] - centre[0], eye[1] - centre[1]
            a = d[0] ** 2 + d[1] ** 2
            b = 2 * (ox * d[0] + oy * d[1])
            c = ox * ox + oy * oy - radius * radius
            disc = b * b - 4 * a * c
            if a > 1e-12 and disc >= 0:
                t = (-b - math.sqrt(disc)) / (2 * a)
                if t > 0 and 0 <= eye[2] + t * d[2] <= tall:
                    best = t
            if d[2] < 0:
                # Its top, then the table.
                t = (tall - eye[2]) / d[2]
                x, y = eye[0] + t * d[0] - centre[0], eye[1] + t * d[1] - centre[1]
                if x * x + y * y <= radius * radius:
                    best = min(best, t)
                t = -eye[2] / d[2]
                x, y = eye[0] + t * d[0], eye[1] + t * d[1]
                if 0.2 <= x <= 1.0 and abs(y) <= 0.5:
                    best = min(best, t)
            if best < math.inf:
                depth[v * width + u] = min(65535, round(best * 1000))  # z in mm
    if sys.byteorder != "little":
        depth.byteswap()
    return depth.tobytes(), (f, f, cx, cy), width, height, eye, quaternion(r)


def read_pgm16(path):
    """A binary 16-bit PGM (P5, maxval > 255: big-endian samples) as
    little-endian uint16 bytes, width, height."""
    with open(path, "rb") as fh:
        data = fh.read()
    fields, pos = [], 0
    while len(fields) < 4:
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos)
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        fields.append(data[pos:end])
        pos = end
    if fields[0] != b"P5" or int(fields[3]) <= 255:
        raise SystemExit(f"{path}: not a 16-bit binary PGM")
    width, height = int(fields[1]), int(fields[2])
    samples = array.array("H", data[pos + 1:pos + 1 + 2 * width * height])
    if len(samples) != width * height:
        raise SystemExit(f"{path}: expected {width}x{height} samples, got {len(samples)}")
    if sys.byteorder == "little":
        samples.byteswap()  # PGM is big-endian
    return samples.tobytes(), width, height


# --- the call ---------------------------------------------------------------

def describe(resp):
    # OUTCOME_NEXT_VIEW -> "next view", in words as graspd call prints it.
    outcome = pb.Outcome.Name(resp.outcome).removeprefix("OUTCOME_").lower().replace("_", " ")
    print(f"{outcome}: {resp.reason}")
    print(f"  frame: {resp.frame}")
    if resp.outcome == pb.OUTCOME_GRASP:
        g = resp.grasp
        p, q = g.pose.position, g.pose.orientation
        print(f"  TCP at ({p.x:+.3f}, {p.y:+.3f}, {p.z:+.3f}) m, "
              f"orientation (x,y,z,w) ({q.x:+.3f}, {q.y:+.3f}, {q.z:+.3f}, {q.w:+.3f})")
        pp = g.pre_grasp.position
        print(f"  pre-grasp at ({pp.x:+.3f}, {pp.y:+.3f}, {pp.z:+.3f}) m; "
              f"open to {g.opening_m:.3f} m for an object {g.object_width_m:.3f} m wide")
    elif resp.outcome == pb.OUTCOME_NEXT_VIEW:
        n = resp.next_view
        p = n.sensor_pose.position
        print(f"  look next from ({p.x:+.3f}, {p.y:+.3f}, {p.z:+.3f}) m "
              f"({n.rule} rule, triggered by {n.trigger})")
        for a in n.alternatives:  # the same view from the plane's other side
            q = a.position
            print(f"  or, if the arm cannot reach that, from ({q.x:+.3f}, {q.y:+.3f}, {q.z:+.3f}) m")
    t = resp.timings
    print(f"  server: queue {t.queue_ms:.2f} ms, decode {t.decode_ms:.2f} ms, "
          f"plan {t.plan_ms:.2f} ms")


def grpc_target(addr, tls):
    """host:port from the forms users write: host:port, http://host:port[/]
    or, with TLS (--tls-ca), https://host:port."""
    a = addr.strip()
    if a.startswith("https://"):
        if not tls:
            sys.exit(f"--addr {addr}: https:// needs --tls-ca FILE, the CA that signed "
                     "graspd's certificate")
        a = a[len("https://"):]
    if a.startswith("http://"):
        a = a[len("http://"):]
    a = a.rstrip("/")
    host, _, port = a.rpartition(":")
    if not host or not port.isdigit() or "/" in a:
        sys.exit(f"--addr {addr}: expected HOST:PORT (e.g. 127.0.0.1:50051 or http://localhost:50051)")
    return a


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--addr", default="127.0.0.1:50051",
                    help="graspd host:port, http://host:port or (with --tls-ca) https://host:port")
    ap.add_argument("--robot", default="ur5", help="robot profile id (see ListRobots)")
    ap.add_argument("--depth", help="16-bit PGM depth image [mm]; default: a synthetic view")
    ap.add_argument("--k", help="fx,fy,cx,cy [px] of the depth camera (with --depth)")
    ap.add_argument("--joints", help="the arm's joint angles [rad], comma-separated, in the "
                    "robot's joint order (with --depth)")
    ap.add_argument("--timeout", type=float, default=5.0, help="deadline [s]")
    ap.add_argument("--token", help="bearer token of the robot's credential (prefer --token-file)")
    ap.add_argument("--token-file", help="a file holding the bearer token")
    ap.add_argument("--tls-ca", help="TLS: the CA certificate (PEM) that signed graspd's")
    ap.add_argument("--tls-cert", help="mTLS: this client's certificate (PEM), with --tls-key")
    ap.add_argument("--tls-key", help="mTLS: this client's private key (PEM)")
    ap.add_argument("--last-view", action="store_true",
                    help="the robot will not look again: ask for no next view")
    ap.add_argument("--expect", choices=["grasp", "next_view", "no_object", "no_grasp"],
                    help="exit 1 unless the answer is this outcome (for tests)")
    args = ap.parse_args()

    options = [
        ("grpc.max_send_message_length", 64 << 20),
        ("grpc.max_receive_message_length", 64 << 20),
    ]
    target = grpc_target(args.addr, args.tls_ca)
    if args.tls_ca:
        if bool(args.tls_cert) != bool(args.tls_key):
            ap.error("--tls-cert and --tls-key go together")
        read = lambda p: open(p, "rb").read() if p else None
        creds = grpc.ssl_channel_credentials(root_certificates=read(args.tls_ca),
                                             private_key=read(args.tls_key),
                                             certificate_chain=read(args.tls_cert))
        channel = grpc.secure_channel(target, creds, options=options)
    else:
        if args.tls_cert:
            ap.error("--tls-cert needs --tls-ca")
        channel = grpc.insecure_channel(target, options=options)
    if args.token and args.token_file:
        ap.error("give --token or --token-file, not both")
    token = args.token or (open(args.token_file).read().strip() if args.token_file else None)
    # The credential goes with every call, as `authorization: Bearer TOKEN`.
    metadata = [("authorization", f"Bearer {token}")] if token else []
    stub = pb_grpc.GraspPlannerStub(channel)
    robot = stub.GetRobot(pb.GetRobotRequest(id=args.robot), timeout=args.timeout,
                          metadata=metadata)
    print(f"robot {robot.id}: base {robot.base_link}, flange {robot.flange_link}, "
          f"joints {[j.name for j in robot.joints]}, "
          f"gripper opens to {robot.gripper.max_opening_m:.3f} m")

    req = pb.PlanRequest(robot_id=args.robot, request_id="python-example",
                         last_view=args.last_view)
    if args.depth:
        if not (args.k and args.joints):
            ap.error("--depth needs --k and --joints")
        data, width, height = read_pgm16(args.depth)
        fx, fy, cx, cy = (float(v) for v in args.k.split(","))
        joints = [float(v) for v in args.joints.split(",")]
        req.joint_state.name.extend(j.name for j in robot.joints)
        req.joint_state.position.extend(joints)
    else:
        data, (fx, fy, cx, cy), width, height, eye, q = render_bottle()
        # A synthetic camera has no arm: send its pose instead of joints.
        req.world_from_sensor.position.x, req.world_from_sensor.position.y, \
            req.world_from_sensor.position.z = eye
        o = req.world_from_sensor.orientation
        o.x, o.y, o.z, o.w = q
    req.depth.width, req.depth.height = width, height
    req.depth.encoding, req.depth.step = "16UC1", 2 * width
    req.depth.data = data
    req.depth.codec = pb.CODEC_NONE  # CODEC_ZSTD with the zstandard package: ~10x smaller
    req.depth.camera_info.k.extend([fx, 0, cx, 0, fy, cy, 0, 0, 1])

    try:
        resp = stub.Plan(req, timeout=args.timeout, metadata=metadata)
    except grpc.RpcError as e:
        # Every refusal names the field and the limit.
        print(f"refused: {e.code().name}: {e.details()}", file=sys.stderr)
        return 2
    describe(resp)
    if args.expect and pb.Outcome.Name(resp.outcome) != "OUTCOME_" + args.expect.upper():
        print(f"expected {args.expect}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
