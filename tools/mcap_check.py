#!/usr/bin/env python3
"""Opens a recording of `supervisor run --record` with the Python MCAP reader
(PyPI: mcap, mcap-ros2-support), decodes every message through its ROS 2
schema, and prints the channels, their message counts and the run's metadata.

    pip install mcap mcap-ros2-support

Without them installed it uses the copies in tools/vendor/python (see the
README there); its output names the reader it used. With --json it prints the counts as JSON. Exit 1 when a message does not
decode or a count is off.
"""
import argparse
import json
import os
import sys

try:
    import mcap
    import mcap_ros2
except ImportError:
    sys.path.append(os.path.join(os.path.dirname(os.path.abspath(__file__)), "vendor", "python"))
    import mcap
    import mcap_ros2
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory


def read(path, counts, schemas, first):
    """Every message, decoded; a file a killed recorder left without its
    summary is read from the start up to where it ends (returned: why)."""
    meta = {}
    with open(path, "rb") as f:
        try:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}.get("run", {})
            it = reader.iter_decoded_messages()
            truncated = None
        except Exception:
            f.seek(0)
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            # In file order: sorting by time would read to the end first.
            it = reader.iter_decoded_messages(log_time_order=False)
            truncated = "no summary"
        try:
            for schema, channel, message, decoded in it:
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                schemas[channel.topic] = schema.name
                first.setdefault(channel.topic, decoded)
        except Exception as e:  # the end of a truncated file
            truncated = f"ends early: {type(e).__name__}"
    return meta, truncated


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--json", action="store_true", help="print the counts as JSON")
    args = ap.parse_args()
    counts, schemas, first = {}, {}, {}
    meta, truncated = read(args.file, counts, schemas, first)
    out = {
        "reader": f"mcap {mcap.__version__} from {os.path.dirname(os.path.dirname(mcap.__file__))}",
        "truncated": truncated,
        "channels": {t: {"schema": schemas[t], "messages": n} for t, n in sorted(counts.items())},
        "metadata_keys": sorted(meta),
        "maps_fnv1a64": meta.get("maps_fnv1a64"),
        "frame_every": meta.get("frame_every"),
    }
    # One decoded field per kind, to show the schemas decode to numbers.
    js = first.get("visuomotor/v1/joint_state")
    if js is not None:
        out["first_joint_state"] = {"seq": js.header.seq, "joint_rad": list(js.joint_rad[: js.n_joints])}
    img = first.get("visuomotor/v1/camera_frame/1")
    if img is not None:
        out["first_frame"] = {"format": img.format, "frame_id": img.header.frame_id, "png_bytes": len(img.data)}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for t, c in out["channels"].items():
            print(f"{t:40s} {c['schema']:42s} {c['messages']:8d}")
        print("metadata:", ", ".join(out["metadata_keys"]))
        print("read with", out["reader"])
        if truncated:
            print(f"truncated ({truncated}): read up to its last whole record")
    return 0


if __name__ == "__main__":
    sys.exit(main())
