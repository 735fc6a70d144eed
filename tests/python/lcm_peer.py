"""The official LCM Python binding (PyPI lcm==1.5.3) and the Python types that its
lcm-gen generates, used as an independent peer by the Rust interop tests.

Usage: lcm_peer.py fingerprints PKG...        -> "pkg.type 0xFINGERPRINT" lines
       lcm_peer.py reencode < lines           -> decode "pkg.type HEX" lines, re-encode
       lcm_peer.py generate COUNT SEED PKG... -> random instances of every type, "pkg.type HEX"
       lcm_peer.py echo URL COUNT TIMEOUT_S   -> republish PING_<x> messages on PONG_<x>
       lcm_peer.py json < lines               -> check "pkg.type HEX JSON" lines against the
                                                 official decoder and "schema pkg.type JSON"
                                                 lines with PyPI jsonschema; "ok N" or the first
                                                 disagreement
       lcm_peer.py mcap LOG MCAP              -> check an MCAP export against the LCM log it
                                                 came from, read with the official EventLog;
                                                 "ok N" or the first disagreement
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


def plain(value, typename, pkg):
    """A decoded LCM value as the JSON form hrc's write_json writes: structs as dicts,
    arrays as lists, bytes as lists of ints, floats as the f32 they encode."""
    if isinstance(value, (list, tuple)):
        return [plain(v, typename, pkg) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if typename in PRIMITIVES:
        if typename in ("float", "double") and (value != value or abs(value) == float("inf")):
            return None
        return value
    cls = type(value)
    return {slot: plain(getattr(value, slot), t, pkg) for slot, t in zip(cls.__slots__, cls.__typenames__)}


def compare(ours, theirs, where):
    """The first path where two JSON values differ, or None. Floats compare exactly;
    f32 values are compared after rounding both to f32."""
    if isinstance(theirs, dict):
        if not isinstance(ours, dict) or list(ours.keys()) != list(theirs.keys()):
            return where + ": keys %r against %r" % (list(ours) if isinstance(ours, dict) else ours, list(theirs))
        for k in theirs:
            d = compare(ours[k], theirs[k], where + "." + k)
            if d:
                return d
        return None
    if isinstance(theirs, list):
        if not isinstance(ours, list) or len(ours) != len(theirs):
            return where + ": %r against %r" % (ours, theirs)
        for i, (o, t) in enumerate(zip(ours, theirs)):
            d = compare(o, t, "%s[%d]" % (where, i))
            if d:
                return d
        return None
    if isinstance(theirs, bool) or isinstance(ours, bool):
        return None if ours is theirs else where + ": %r against %r" % (ours, theirs)
    if isinstance(theirs, float) and isinstance(ours, (int, float)):
        if float(ours) == theirs:
            return None
        if struct.pack(">f", float(ours)) == struct.pack(">f", theirs):
            return None
        return where + ": %r against %r" % (ours, theirs)
    return None if ours == theirs and type(ours) is type(theirs) else where + ": %r against %r" % (ours, theirs)


def check_json(lines):
    import json
    import jsonschema
    schemas, n = {}, 0
    for line in lines:
        line = line.rstrip("\n")
        if line.startswith("schema "):
            _, name, text = line.split(" ", 2)
            schema = json.loads(text)
            jsonschema.Draft202012Validator.check_schema(schema)
            schemas[name] = jsonschema.Draft202012Validator(schema)
            continue
        name, hexdata, text = line.split(" ", 2)
        ours = json.loads(text)
        cls = load(name)
        theirs = plain(cls.decode(bytes.fromhex(hexdata)), name, name.rsplit(".", 1)[0])
        d = compare(ours, theirs, name)
        if d:
            return "differs at " + d
        errors = sorted(schemas[name].iter_errors(ours), key=str)
        if errors:
            return "%s: not valid under its schema: %s" % (name, errors[0].message)
        n += 1
    return "ok %d" % n


def check_mcap(log_path, mcap_path):
    import json
    import jsonschema
    import lcm
    from mcap.reader import make_reader
    # The project's channels and their types, as the MCAP export maps them.
    channel_types = {}
    expected = []
    for event in lcm.EventLog(log_path, "r"):
        expected.append((event.channel, event.timestamp, event.data))
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            if schema.encoding != "jsonschema" or channel.message_encoding != "json":
                return "%s: encodings %s/%s" % (channel.topic, schema.encoding, channel.message_encoding)
            if channel.metadata.get("lcm_type") != schema.name:
                return "%s: lcm_type %r, schema %r" % (channel.topic, channel.metadata, schema.name)
            validator = jsonschema.Draft202012Validator(json.loads(schema.data))
            channel_types[channel.topic] = (load(schema.name), validator)
        got = [(c.topic, m.log_time, m.publish_time, m.data) for _, c, m in reader.iter_messages(log_time_order=False)]
    wanted = [e for e in expected if e[0] in channel_types]
    if len(got) != len(wanted):
        return "MCAP has %d messages, the log %d on its channels" % (len(got), len(wanted))
    for (topic, log_time, publish_time, data), (channel, stamp, raw) in zip(got, wanted):
        if topic != channel or log_time != stamp * 1000:
            return "order: %s at %d against %s at %d" % (topic, log_time, channel, stamp * 1000)
        cls, validator = channel_types[topic]
        msg = cls.decode(raw)
        if publish_time != max(msg.utime, 0) * 1000:
            return "%s: publish time %d, message utime %d" % (topic, publish_time, msg.utime)
        ours = json.loads(data)
        d = compare(ours, plain(msg, cls.__name__, ""), topic)
        if d:
            return "differs at " + d
        errors = list(validator.iter_errors(ours))
        if errors:
            return "%s: not valid under its schema: %s" % (topic, errors[0].message)
    return "ok %d" % len(got)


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
    elif cmd == "mcap":
        print(check_mcap(sys.argv[2], sys.argv[3]))
    elif cmd == "json":
        print(check_json(sys.stdin))
    else:
        sys.exit("unknown command " + cmd)


if __name__ == "__main__":
    main()
