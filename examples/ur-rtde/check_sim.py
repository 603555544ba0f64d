"""SDU's ur_rtde (PyPI `ur-rtde`) against `graspd ur-sim`.

  read HOST Q1,...,Q6   actual_q over RTDE equals the given joints; the
                        dashboard says the arm is running.
  watch HOST SECONDS    samples actual_q until the arm has moved and come to
                        rest (or SECONDS pass); prints the final joints.

ur_rtde always dials port 30004 (RTDE) and 29999 (dashboard) on HOST, so
the simulator runs on a loopback address of its own (127.0.0.0/8).
"""
import sys
import time

import dashboard_client
import rtde_receive

PLAYING = 2  # runtime_state, as UR's RTDE guide numbers it


def read(host, joints):
    want = [float(v) for v in joints.split(",")]
    r = rtde_receive.RTDEReceiveInterface(host, 125.0, ["timestamp", "actual_q", "runtime_state"])
    try:
        time.sleep(0.1)
        q = r.getActualQ()
        t = r.getTimestamp()
        if len(q) != 6 or any(abs(a - b) > 1e-9 for a, b in zip(q, want)):
            sys.exit(f"actual_q {q} is not the simulated arm's {want}")
        if t <= 0.0:
            sys.exit(f"timestamp {t}: no data package arrived")
        print(f"ur_rtde read actual_q {q} at t = {t:.3f} s")
    finally:
        r.disconnect()
    # The default recipe: every variable the library asks for by default.
    full = rtde_receive.RTDEReceiveInterface(host)
    try:
        time.sleep(0.1)
        mode, safety = full.getRobotMode(), full.getSafetyMode()
        if (mode, safety) != (7, 1):
            sys.exit(f"robot_mode {mode}, safety_mode {safety}: want 7 (RUNNING), 1 (NORMAL)")
        print(f"default recipe: robot_mode {mode}, safety_mode {safety}, TCP {full.getActualTCPPose()}")
    finally:
        full.disconnect()
    d = dashboard_client.DashboardClient(host)
    d.connect()
    try:
        answer = d.robotmode()
        if "RUNNING" not in answer:
            sys.exit(f"dashboard robotmode: {answer!r}")
        print(f"dashboard: {answer}; remote control: {d.isInRemoteControl()}")
    finally:
        d.disconnect()


def watch(host, seconds):
    r = rtde_receive.RTDEReceiveInterface(host, 125.0, ["actual_q", "actual_qd", "runtime_state"])
    try:
        time.sleep(0.1)
        start = r.getActualQ()
        print("watching from", start, flush=True)
        until = time.time() + float(seconds)
        seen, played, rest_since = set(), False, None
        while time.time() < until:
            q = r.getActualQ()
            played |= r.getRuntimeState() == PLAYING
            seen.add(tuple(round(v, 4) for v in q))
            moved = any(abs(a - b) > 1e-3 for a, b in zip(q, start))
            still = all(abs(v) < 1e-6 for v in r.getActualQd()) and r.getRuntimeState() != PLAYING
            if moved and still:
                rest_since = rest_since or time.time()
                if time.time() - rest_since > 0.3:
                    break
            else:
                rest_since = None
            time.sleep(0.004)
        else:
            sys.exit(f"the arm did not move and come to rest within {seconds} s")
        if len(seen) < 10 or not played:
            sys.exit(f"saw {len(seen)} distinct positions, playing: {played}: not a move")
        print(f"saw the arm move through {len(seen)} positions while the program played")
        print("final " + ",".join(f"{v:.6f}" for v in r.getActualQ()))
    finally:
        r.disconnect()


if __name__ == "__main__":
    mode = sys.argv[1] if len(sys.argv) > 1 else ""
    if mode == "read" and len(sys.argv) == 4:
        read(sys.argv[2], sys.argv[3])
    elif mode == "watch" and len(sys.argv) == 4:
        watch(sys.argv[2], sys.argv[3])
    else:
        sys.exit(__doc__)
