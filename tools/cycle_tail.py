#!/usr/bin/env python3
"""Where a recorded run's slowest cycles lose their time: reads a recording of
`supervisor run --record` and sets the slowest cycles' chain, segment by
segment, beside the middle ones', and the end-to-end latency by the
controller's state.

    python3 tools/cycle_tail.py out/run.mcap [--slowest 1] [--json]

Each cycle report carries the cycle's stamps (the servo's send, each camera's
receipt and send, the tracker's, the controller's, the command's arrival) and
each stage's work. A cycle's e2e is the command's arrival less the state's
send. The segments:

    servo to last camera   the state sent to the last camera's receipt
    last camera's send     to the last camera's send (its check and send)
    camera to tracker      the last camera's send to the tracker's receipt
    tracker                the tracker's receipt to its send (its work: tracker work)
    tracker to controller  the tracker's send to the controller's receipt
    controller             the controller's receipt to its send
    controller to servo    the controller's send to the command's arrival

A segment that is as much slower as the others in the slowest cycles points
at the machine (a CPU taken away) rather than at one stage. Cycles without a
command (a deadline missed) or without every stamp are left out and counted.

Uses the Python MCAP reader (PyPI: mcap, mcap-ros2-support), or the copies in
tools/vendor/python. Exit 2 for a file that cannot be read or a bad
argument, 1 for a recording with no complete cycle.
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

REPORTS = "visuomotor/v1/cycle_report"
STATUS = "visuomotor/v1/controller_status"
# vm_msgs::controller_state.
STATES = ["idle", "planning", "following", "reached", "holding", "failed", "learning", "learned"]
SEGMENTS = [
    "servo to last camera",
    "last camera's send",
    "camera to tracker",
    "tracker",
    "tracker to controller",
    "controller",
    "controller to servo",
]
WORK = ["tracker work", "controller work"]


def messages(path):
    """(topic, decoded) of the cycle reports and controller statuses, in file
    order; a file a killed recorder left without its summary is read from
    the start up to where it ends."""
    for seeking in (True, False):
        read = 0
        with open(path, "rb") as f:
            try:
                factories = [DecoderFactory()]
                reader = make_reader(f, decoder_factories=factories) if seeking \
                    else NonSeekingReader(f, decoder_factories=factories)
                for _schema, channel, _message, decoded in reader.iter_decoded_messages(
                        topics=[REPORTS, STATUS], log_time_order=False):
                    read += 1
                    yield channel.topic, decoded
                return
            except Exception:
                if read > 0:
                    return  # the end of a truncated file
                if not seeking:
                    raise  # not a recording at all


def cycle(t):
    """A cycle report's trace as µs per segment, or None without every stamp."""
    cam_in, cam_sent = max(t.camera_in_ns), max(t.camera_sent_ns)
    stamps = [t.state_sent_ns, cam_in, cam_sent, t.tracker_in_ns, t.tracker_sent_ns,
              t.controller_in_ns, t.controller_sent_ns, t.command_in_ns]
    if min(stamps) == 0 or min(t.camera_in_ns) == 0:
        return None
    if any(b < a for a, b in zip(stamps, stamps[1:])):
        return None
    row = {name: (b - a) / 1e3 for name, a, b in zip(SEGMENTS, stamps, stamps[1:])}
    row["e2e"] = (t.command_in_ns - t.state_sent_ns) / 1e3
    row["tracker work"] = t.tracker_exec_ns / 1e3
    row["controller work"] = t.controller_exec_ns / 1e3
    return row


def quantile(values, q):
    s = sorted(values)
    return s[round(q * (len(s) - 1))] if s else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", help="a recording of `supervisor run --record`")
    ap.add_argument("--slowest", type=float, default=1.0,
                    help="the share of cycles, in percent, counted as the slowest (default 1)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    if not 0 < args.slowest < 50:
        print(f"cycle_tail: --slowest must be above 0 and below 50 (percent), got {args.slowest}", file=sys.stderr)
        sys.exit(2)
    if not os.path.isfile(args.file):
        print(f"cycle_tail: {args.file}: no such file", file=sys.stderr)
        sys.exit(2)
    rows, states, incomplete = {}, {}, 0
    try:
        for topic, m in messages(args.file):
            if topic == REPORTS:
                row = cycle(m.trace)
                if row is None:
                    incomplete += 1
                else:
                    rows[m.header.seq] = row
            else:
                states[m.joint_state_seq] = m.state
    except Exception as e:
        print(f"cycle_tail: {args.file}: cannot read it as a recording ({type(e).__name__}: {e})", file=sys.stderr)
        sys.exit(2)
    if not rows:
        print(f"cycle_tail: {args.file}: no complete cycle in it ({incomplete} cycle reports without every stamp)",
              file=sys.stderr)
        sys.exit(1)
    by_e2e = sorted(rows.values(), key=lambda r: r["e2e"])
    n = len(by_e2e)
    middle = by_e2e[int(0.45 * n):max(int(0.55 * n), int(0.45 * n) + 1)]
    slowest = by_e2e[min(int((1 - args.slowest / 100) * n), n - 1):]
    mean = lambda sel, k: sum(r[k] for r in sel) / len(sel)
    columns = ["e2e"] + SEGMENTS + WORK
    table = {k: {"middle_10pct_us": mean(middle, k), "slowest_us": mean(slowest, k)} for k in columns}
    by_state = {}
    for seq, row in rows.items():
        code = states.get(seq)
        name = STATES[code] if code is not None and code < len(STATES) else "unknown"
        by_state.setdefault(name, []).append(row["e2e"])
    state_rows = {name: {"cycles": len(v), "e2e_p50_us": quantile(v, 0.5), "e2e_p99_us": quantile(v, 0.99)}
                  for name, v in sorted(by_state.items(), key=lambda kv: -len(kv[1]))}
    e2e = [r["e2e"] for r in by_e2e]
    out = {
        "file": args.file,
        "cycles": n,
        "incomplete_cycles": incomplete,
        "e2e_p50_us": quantile(e2e, 0.5),
        "e2e_p99_us": quantile(e2e, 0.99),
        "slowest_pct": args.slowest,
        "slowest_cycles": len(slowest),
        # The segments of the chain, in order: they add up to the e2e.
        "chain": SEGMENTS,
        "segments": table,
        "by_controller_state": state_rows,
    }
    if args.json:
        print(json.dumps(out))
        return
    print(f"{args.file}: {n} cycles ({incomplete} without every stamp left out), "
          f"e2e p50 {out['e2e_p50_us']:.1f} µs, p99 {out['e2e_p99_us']:.1f} µs")
    print(f"{'mean, µs':<24}{'middle 10 %':>12}{f'slowest {args.slowest:g} %':>14}{'ratio':>8}")
    for k in columns:
        a, b = table[k]["middle_10pct_us"], table[k]["slowest_us"]
        ratio = f"{b / a:.1f}" if a > 0 else "-"
        print(f"{k:<24}{a:>12.1f}{b:>14.1f}{ratio:>8}")
    print(f"{'controller state':<24}{'cycles':>12}{'e2e p50':>10}{'e2e p99':>10}")
    for name, r in state_rows.items():
        print(f"{name:<24}{r['cycles']:>12}{r['e2e_p50_us']:>10.1f}{r['e2e_p99_us']:>10.1f}")


if __name__ == "__main__":
    main()
