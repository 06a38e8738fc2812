#!/usr/bin/env python3
"""Checks a zsel bag with an independent reader from PyPI, decoding every message.

Usage: check_bag.py {rosbags|mcap} BAG.mcap EXPECTED.json

EXPECTED.json (written by the Rust test) holds every message written, in order:
{"topics": {name: {"type", "count", "reliability", "durability", "depth"}},
 "messages": [{"topic", "type", "log_time", "value": {field: ...}}]}.
`rosbags` (strict: refuses a profile other than "ros2") builds its types from the bag's own
ros2msg schemas; `mcap` + `mcap-ros2-support` decode with their own ros2msg parser. Prints one
line per topic and exits non-zero with the first mismatch.
"""
import json
import math
import sys
from pathlib import Path


def plain(value):
    """Decoded message -> JSON-like Python values (dicts, lists, numbers, strings)."""
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return plain(value.tolist())
    if isinstance(value, (bytes, bytearray, memoryview)):
        return list(bytes(value))
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    fields = getattr(value, "__dataclass_fields__", None) or getattr(value, "__slots__", None)
    if fields is None:
        fields = [k for k in vars(value) if not k.startswith("_")]
    return {name: plain(getattr(value, name)) for name in fields if not name.startswith("_")}


def same(expected, actual, path):
    """Raises AssertionError naming the first field that differs."""
    if isinstance(expected, dict):
        if not isinstance(actual, dict):
            raise AssertionError(f"{path}: expected a message, got {actual!r}")
        for key, sub in expected.items():
            if key not in actual:
                raise AssertionError(f"{path}.{key}: missing in decoded message (fields {sorted(actual)})")
            same(sub, actual[key], f"{path}.{key}")
    elif isinstance(expected, list):
        if not isinstance(actual, list) or len(actual) != len(expected):
            raise AssertionError(f"{path}: expected {len(expected)} elements, got {actual!r:.200}")
        for i, (e, a) in enumerate(zip(expected, actual)):
            same(e, a, f"{path}[{i}]")
    elif isinstance(expected, float) or isinstance(actual, float):
        if not math.isclose(float(expected), float(actual), rel_tol=1e-6, abs_tol=1e-30):
            raise AssertionError(f"{path}: expected {expected!r}, got {actual!r}")
    elif expected != actual:
        raise AssertionError(f"{path}: expected {expected!r}, got {actual!r}")


def read_rosbags(bag):
    """(topics, messages) as rosbags' AnyReader sees them."""
    from rosbags.highlevel import AnyReader

    topics, messages = {}, []
    with AnyReader([bag]) as reader:
        for c in reader.connections:
            qos = c.ext.offered_qos_profiles
            topics[c.topic] = {
                "type": c.msgtype,
                "count": c.msgcount,
                "encoding": c.ext.serialization_format,
                "qos": [(q.reliability.name.lower(), q.durability.name.lower(), q.depth) for q in qos],
            }
        for connection, timestamp, raw in reader.messages():
            decoded = reader.deserialize(raw, connection.msgtype)
            messages.append((connection.topic, connection.msgtype, timestamp, plain(decoded)))
    return topics, messages


# rmw enum numbers, as Humble's rosbag2 writes the policies (Jazzy writes the names).
RELIABILITY = {1: "reliable", 2: "best_effort"}
DURABILITY = {1: "transient_local", 2: "volatile"}


def policy(value, numbers):
    """A QoS policy as its name, whether written as a number or a name."""
    return numbers.get(value, f"unknown {value!r}") if isinstance(value, int) else str(value)


def read_mcap(bag):
    """(topics, messages) as the mcap reader with the ros2 decoder sees them."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from ruamel.yaml import YAML

    topics, messages = {}, []
    with open(bag, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        if header.profile != "ros2":
            raise AssertionError(f"MCAP profile is {header.profile!r}, expected 'ros2'")
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise AssertionError("the bag has no summary/statistics")
        for cid, channel in summary.channels.items():
            schema = summary.schemas[channel.schema_id]
            if schema.encoding != "ros2msg":
                raise AssertionError(f"{channel.topic}: schema encoding {schema.encoding!r}, expected ros2msg")
            profiles = YAML(typ="safe").load(channel.metadata["offered_qos_profiles"])
            topics[channel.topic] = {
                "type": schema.name,
                "count": summary.statistics.channel_message_counts.get(cid, 0),
                "encoding": channel.message_encoding,
                "qos": [(policy(p["reliability"], RELIABILITY), policy(p["durability"], DURABILITY), p["depth"]) for p in profiles],
            }
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            messages.append((channel.topic, schema.name, message.log_time, plain(decoded)))
    return topics, messages


def main():
    mode, bag, expected_path = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
    expected = json.loads(expected_path.read_text())
    topics, messages = {"rosbags": read_rosbags, "mcap": read_mcap}[mode](bag)

    for name, want in expected["topics"].items():
        got = topics.get(name)
        if got is None:
            raise AssertionError(f"topic {name!r} missing; the bag has {sorted(topics)}")
        if (got["type"], got["count"], got["encoding"]) != (want["type"], want["count"], "cdr"):
            raise AssertionError(f"topic {name!r}: got {got}, expected {want}")
        if len(got["qos"]) != 1:
            raise AssertionError(f"topic {name!r}: expected one offered QoS profile, got {got['qos']}")
        reliability, durability, depth = got["qos"][0]
        if (reliability, durability, depth) != (want["reliability"], want["durability"], want["depth"]):
            raise AssertionError(f"topic {name!r}: QoS {got['qos'][0]}, expected {want}")
        print(f"{mode}: {name} {got['type']} x{got['count']} qos={got['qos'][0]}")
    if len(topics) != len(expected["topics"]):
        raise AssertionError(f"unexpected topics: {sorted(set(topics) - set(expected['topics']))}")

    if len(messages) != len(expected["messages"]):
        raise AssertionError(f"{len(messages)} messages decoded, {len(expected['messages'])} written")
    for i, (want, (topic, type_name, log_time, value)) in enumerate(zip(expected["messages"], messages)):
        where = f"message {i} ({want['topic']})"
        if (topic, type_name, log_time) != (want["topic"], want["type"], want["log_time"]):
            raise AssertionError(f"{where}: got {(topic, type_name, log_time)}")
        same(want["value"], value, where)
    print(f"{mode}: {len(messages)} messages decoded to the values written")


if __name__ == "__main__":
    try:
        main()
    except AssertionError as e:
        print(f"MISMATCH: {e}", file=sys.stderr)
        sys.exit(1)
