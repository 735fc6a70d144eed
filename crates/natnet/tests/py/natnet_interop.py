"""Independent NatNet client for hrc-natnet's interop test (tests/it/interop.rs).

Uses the PyPI package `natnet` (TimSchneider42/python-natnet-client) in unicast mode: connects to
the Rust test server, requests the model definitions, receives a few frames and prints what it
decoded as one JSON line prefixed with "RESULT ". Exit 2 on a timeout, 3 if `natnet` is missing.
"""

import argparse
import importlib.metadata
import json
import sys
import time

try:
    import natnet
except ImportError as e:  # the Rust test turns this into a message naming the pip package
    print(f"IMPORT_ERROR {e}", file=sys.stderr)
    sys.exit(3)


def rigid_body(rb):
    return {
        "id": rb.id_num,
        "pos": list(rb.pos),
        "rot": list(rb.rot),
        "error": rb.marker_error,
        "valid": rb.tracking_valid,
    }


def labeled_marker(m):
    return {"id": m.id_num, "pos": list(m.pos), "size": m.size, "params": m.param, "residual": m.residual}


def frame(f):
    return {
        "frame_number": f.prefix.frame_number,
        "rigid_bodies": [rigid_body(rb) for rb in f.rigid_bodies],
        "skeletons": [{"id": s.id_num, "bones": [rigid_body(b) for b in s.rigid_bodies]} for s in f.skeletons],
        "assets": [
            {"id": a.asset_id, "markers": [m.marker_id for m in a.markers]} for a in (f.assets or ())
        ],
        "labeled_markers": [labeled_marker(m) for m in f.labeled_markers],
        "timestamp": f.suffix.timestamp,
        "timecode": f.suffix.timecode,
    }


def models(d):
    return {
        "rigid_bodies": [
            {
                "name": rb.name,
                "id": rb.id_num,
                "parent_id": rb.parent_id,
                "marker_names": [m.name for m in rb.markers],
            }
            for rb in d.rigid_bodies
        ],
        "marker_sets": [{"name": m.name, "marker_names": list(m.marker_names)} for m in d.marker_sets],
    }


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--server-ip", default="127.0.0.1")
    parser.add_argument("--local-ip", default="127.0.0.1")
    parser.add_argument("--command-port", type=int, required=True)
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--timeout", type=float, default=10.0)
    args = parser.parse_args()

    frames = []
    descriptions = []
    client = natnet.NatNetClient(
        server_ip_address=args.server_ip,
        local_ip_address=args.local_ip,
        command_port=args.command_port,
        use_multicast=False,
    )
    client.on_data_frame_received_event.handlers.append(lambda f: frames.append(frame(f)))
    client.on_data_description_received_event.handlers.append(lambda d: descriptions.append(models(d)))
    client.connect(timeout=args.timeout)
    info = client.server_info
    client.request_modeldef()

    deadline = time.time() + args.timeout
    while (len(frames) < args.frames or not descriptions) and time.time() < deadline:
        client.update_sync()
        time.sleep(0.005)
    client.shutdown()
    if len(frames) < args.frames or not descriptions:
        print(f"timeout: {len(frames)} frame(s), {len(descriptions)} description message(s)", file=sys.stderr)
        sys.exit(2)

    result = {
        "natnet_package_version": importlib.metadata.version("natnet"),
        "server": {
            "app_name": info.application_name,
            "app_version": list(info.server_version.components),
            "natnet_version": list(info.nat_net_protocol_version.components),
        },
        "models": descriptions[0],
        "frames": frames[: args.frames],
    }
    print("RESULT " + json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
