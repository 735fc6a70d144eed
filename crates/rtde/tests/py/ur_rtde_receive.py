"""Reads an RTDE controller with PyPI ur-rtde's RTDEReceiveInterface; prints one JSON object.

Usage: python3 ur_rtde_receive.py [HOST]   (ur-rtde always uses port 30004)

Run by crates/rtde/tests/ur_rtde.rs against the crate's RtdeServer. Exit codes:
0 ok, 3 ur-rtde not importable, 4 no data arrived.
"""

import json
import sys
import time

try:
    import rtde_receive
except ImportError as exc:  # the Rust test turns this into a pip hint
    print(f"IMPORT_ERROR: {exc}", file=sys.stderr)
    sys.exit(3)

try:
    from importlib.metadata import version

    UR_RTDE_VERSION = version("ur-rtde")
except Exception:  # metadata missing: report unknown, the import worked
    UR_RTDE_VERSION = "unknown"

HOST = sys.argv[1] if len(sys.argv) > 1 else "127.0.0.1"
VARIABLES = ["timestamp", "actual_q", "actual_qd", "actual_TCP_pose", "robot_mode", "safety_mode"]

r = rtde_receive.RTDEReceiveInterface(HOST, 500.0, VARIABLES)
deadline = time.time() + 10.0
while r.getTimestamp() == 0.0 and time.time() < deadline:
    time.sleep(0.01)
if r.getTimestamp() == 0.0:
    print("no data package arrived within 10 s", file=sys.stderr)
    sys.exit(4)

timestamps = []
for _ in range(10):
    timestamps.append(r.getTimestamp())
    time.sleep(0.01)

result = {
    "ur_rtde_version": UR_RTDE_VERSION,
    "connected": bool(r.isConnected()),
    "timestamps": timestamps,
    "actual_q": list(r.getActualQ()),
    "actual_qd": list(r.getActualQd()),
    "actual_TCP_pose": list(r.getActualTCPPose()),
    "robot_mode": int(r.getRobotMode()),
    "safety_mode": int(r.getSafetyMode()),
}
r.disconnect()
print(json.dumps(result))
