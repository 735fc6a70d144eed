"""The official LCM Python binding (PyPI lcm==1.5.3) and the Python types that its
lcm-gen generates, used as an independent peer by the Rust interop tests.

Usage: lcm_peer.py fingerprints PKG...        -> "pkg.type 0xFINGERPRINT" lines
       lcm_peer.py reencode < lines           -> decode "pkg.type HEX" lines, re-encode
       lcm_peer.py generate COUNT SEED PKG... -> random instances of every type, "pkg.type HEX"
       lcm_peer.py echo URL COUNT TIMEOUT_S   -> republish PING_<x> messages on PONG_<x>
"""

import importlib
import random
import struct
import sys

PRIMITIVES = {"int8_t", "int16_t", "int32_t", "int64_t", "byte", "float", "double", "string", "boolean"}
PIECES = ["a", "Z", "7", " ", "é", "ß", "°", "→", "µs", "ロボ", "🤖", "_", "\n", '"', "\\"]


def load(full_name):
    pkg, name = full_name.rsplit(".", 1)
    return getattr(importlib.import_module(pkg), name)


def package_types(pkg):
    mod = importlib.import_module(pkg)
    return sorted(n for n in dir(mod) if n.endswith("_t") and hasattr(getattr(mod, n), "_get_packed_fingerprint"))


def random_value(rng, typename, pkg):
    if typename == "int8_t":
        return rng.randint(-128, 127)
    if typename == "int16_t":
        return rng.randint(-(1 << 15), (1 << 15) - 1)
    if typename == "int32_t":
        return rng.randint(-(1 << 31), (1 << 31) - 1)
    if typename == "int64_t":
        return rng.randint(-(1 << 63), (1 << 63) - 1)
    if typename == "byte":
        return rng.randint(0, 255)
    if typename == "boolean":
        return rng.random() < 0.5
    if typename == "float":
        while True:
            v = struct.unpack(">f", rng.getrandbits(32).to_bytes(4, "big"))[0]
            if v == v and abs(v) != float("inf"):
                return v
    if typename == "double":
        while True:
            v = struct.unpack(">d", rng.getrandbits(64).to_bytes(8, "big"))[0]
            if v == v and abs(v) != float("inf"):
                return v
    if typename == "string":
        return "".join(rng.choice(PIECES) for _ in range(rng.randint(0, 12)))
    full = typename if "." in typename else pkg + "." + typename
    return random_instance(rng, load(full), depth=1)


def random_instance(rng, cls, depth=0):
    obj = cls()
    pkg = cls.__module__.split(".")[0]
    lengths = {d for dims in cls.__dimensions__ if dims for d in dims if isinstance(d, str)}
    for slot, typename, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        if slot in lengths:
            # Keep recursive types finite.
            setattr(obj, slot, rng.randint(0, 3) if depth < 3 else 0)
            continue

        def build(level):
            if dims is None or level == len(dims):
                return random_value(rng, typename, pkg) if typename in PRIMITIVES else random_instance(
                    rng, load(typename if "." in typename else pkg + "." + typename), depth + 1)
            n = dims[level] if isinstance(dims[level], int) else getattr(obj, dims[level])
            return [build(level + 1) for _ in range(n)]

        setattr(obj, slot, build(0))
    return obj


def main():
    cmd = sys.argv[1]
    if cmd == "fingerprints":
        for pkg in sys.argv[2:]:
            for name in package_types(pkg):
                fp = struct.unpack(">Q", load(pkg + "." + name)._get_packed_fingerprint())[0]
                print("%s.%s 0x%016x" % (pkg, name, fp))
    elif cmd == "reencode":
        for line in sys.stdin:
            name, hexdata = line.split()
            data = bytes.fromhex(hexdata)
            out = load(name).decode(data).encode()
            print("%s %s" % (name, out.hex()))
    elif cmd == "generate":
        count, seed = int(sys.argv[2]), int(sys.argv[3])
        rng = random.Random(seed)
        for pkg in sys.argv[4:]:
            for name in package_types(pkg):
                cls = load(pkg + "." + name)
                for _ in range(count):
                    print("%s.%s %s" % (pkg, name, random_instance(rng, cls).encode().hex()))
    elif cmd == "echo":
        import lcm
        import select
        import time
        url, count, timeout = sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
        lc = lcm.LCM(url)
        seen = [0]
        types = {"PING_STATE": load("hrc.ur10e_state_t"), "PING_MOCAP": load("hrc.mocap_frame_t")}

        def handler(channel, data):
            msg = types[channel].decode(data)
            msg.seq += 1000000
            lc.publish("PONG_" + channel[len("PING_"):], msg.encode())
            seen[0] += 1

        lc.subscribe("PING_.*", handler)
        print("ready", flush=True)
        deadline = time.time() + timeout
        while seen[0] < count and time.time() < deadline:
            r, _, _ = select.select([lc.fileno()], [], [], 0.1)
            if r:
                lc.handle()
        print("echoed %d" % seen[0], flush=True)
    else:
        sys.exit("unknown command " + cmd)


if __name__ == "__main__":
    main()
