"""``vpg bag info FILE [--bandwidth] [--json]``: topics, types, message counts and duration of a
recorded bag (with ``--bandwidth`` also each topic's bytes per second).

A cleanly closed bag is summarised from its Statistics record; a bag without footer (recorder
killed) is scanned up to its last complete chunk and reported as truncated (``vpg bag repair``
makes a complete copy). Exit codes: 0 summarised, 1 not an MCAP file, 2 no such file.

``vpg bag contacts FILE [--contact-limit N] [--push-limit N] [--json]`` (``contacts_main``):
issue 14's "no collisions" recomputed from a simulated run's bag (/vpg/executor_phase,
/sim/contacts, /force_torque_sensor_broadcaster/wrench, /vpg/transitions) by
``contact_check.check_contacts``. Exit codes: 0 clean, 1 collisions, 2 no such file, not a bag,
or a channel missing.
"""
from __future__ import annotations

import argparse
import collections
import json
import logging
import pathlib
import sys

from mcap.reader import make_reader

from .recorder import NotMcapError, check_mcap, is_complete, read_messages

LOG = logging.getLogger(__name__)


def bag_info(path: str | pathlib.Path) -> dict:
    """Summary dict: path, complete, message_count, duration_s, start_ns, end_ns, topics (list of
    {topic, type, count}). FileNotFoundError for no file, NotMcapError for a file that is no bag."""
    path = check_mcap(path)
    complete = is_complete(path)
    counts: dict[str, int] = collections.Counter()
    types: dict[str, str] = {}
    start = end = None
    summary = None
    if complete:
        try:
            with open(path, "rb") as stream:
                summary = make_reader(stream).get_summary()
        except Exception as error:  # a damaged summary: count by scanning, as for a cut bag
            LOG.info("%s: summary unreadable (%s), scanning the records instead", path, error)
            summary = None
    if summary is not None and summary.statistics is not None:
        stats = summary.statistics
        for channel_id, channel in summary.channels.items():
            schema = summary.schemas.get(channel.schema_id)
            types[channel.topic] = schema.name if schema else ""
            counts[channel.topic] += stats.channel_message_counts.get(channel_id, 0)
        if stats.message_count:
            start, end = stats.message_start_time, stats.message_end_time
    else:
        for message in read_messages(path):
            counts[message.topic] += 1
            types[message.topic] = message.type_name
            start = message.log_time_ns if start is None else min(start, message.log_time_ns)
            end = message.log_time_ns if end is None else max(end, message.log_time_ns)
    return {
        "path": str(path),
        "complete": complete,
        "message_count": int(sum(counts.values())),
        "duration_s": (end - start) / 1e9 if start is not None else 0.0,
        "start_ns": start,
        "end_ns": end,
        "topics": [{"topic": t, "type": types.get(t, ""), "count": int(counts[t])} for t in sorted(types)],
    }


def add_bandwidth(info: dict) -> dict:
    """``info`` (from ``bag_info``) with ``bytes`` and ``bytes_per_s`` (serialized message data
    over the bag's duration, log time) for each topic: what a topic costs a network link at the
    rate it was recorded (issue 17: what one cell sends to a learner on another host)."""
    sizes: dict[str, int] = collections.Counter()
    for message in read_messages(info["path"]):
        sizes[message.topic] += len(message.data)
    duration = info["duration_s"]
    for topic in info["topics"]:
        topic["bytes"] = int(sizes[topic["topic"]])
        topic["bytes_per_s"] = topic["bytes"] / duration if duration > 0 else 0.0
    return info


def format_info(info: dict) -> str:
    lines = [f"bag:       {info['path']}" + ("" if info["complete"] else
                                                "   (truncated: no footer, read up to the last chunk; "
                                                "`vpg bag repair` writes a complete copy)"),
             f"messages:  {info['message_count']}", f"duration:  {info['duration_s']:.3f} s", "topics:"]
    width = max([len(t["topic"]) for t in info["topics"]] + [5])
    for topic in info["topics"]:
        rate = f"  {topic['bytes_per_s'] / 1e6:9.3f} MB/s" if "bytes_per_s" in topic else ""
        lines.append(f"  {topic['topic']:<{width}}  {topic['count']:>7}{rate}  {topic['type']}")
    return "\n".join(lines)


PHASE_TOPIC = "/vpg/executor_phase"
CONTACTS_TOPIC = "/sim/contacts"
WRENCH_TOPIC = "/force_torque_sensor_broadcaster/wrench"
TRANSITION_TOPIC = "/vpg/transitions"
# topic -> (type, why it is needed); the Transitions are optional (grasp success then comes from
# the "drop" phase, which the executor runs only for a held object).
CONTACT_CHANNELS = {
    PHASE_TOPIC: ("vpg_interfaces/msg/PrimitivePhase", "executor_node publishes it at each phase start"),
    CONTACTS_TOPIC: ("vpg_interfaces/msg/ContactState", "sim_node's ground-truth contacts; a real cell has none"),
    WRENCH_TOPIC: ("geometry_msgs/msg/WrenchStamped", "sim_node, or the UR driver's force_torque_sensor_broadcaster"),
}


class MissingChannelError(ValueError):
    """The bag lacks a channel (or its messages) the contact check needs."""


def _seconds(stamp) -> float:
    # From whole nanoseconds, as TraceSample.time_ns * 1e-9: a bag and its trace give equal times.
    return (int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)) * 1e-9


def read_contact_records(path: str | pathlib.Path) -> dict:
    """The check's records from a bag: {phases, contacts, wrenches, transitions, counts, complete}.
    Times are header stamps (simulated time), not log times; each record's ``seq`` is the message's
    position in the file, which the check splits at clock resets by (an in-process evaluation
    restarts the clock every run: stamps repeat, and neither they nor the log times it wrote order
    the bag; the file order does). FileNotFoundError / NotMcapError for a bad file,
    MissingChannelError naming the channel that has no messages or the wrong type."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message
    from vpg_interfaces.msg import ContactState, PrimitivePhase, Transition

    from .contact_check import ContactPair, ContactRecord, PhaseRecord, TransitionRecord, WrenchRecord
    path = check_mcap(path)
    expected = {topic: kind for topic, (kind, _) in CONTACT_CHANNELS.items()}
    expected[TRANSITION_TOPIC] = "vpg_interfaces/msg/Transition"
    classes = {PHASE_TOPIC: PrimitivePhase, CONTACTS_TOPIC: ContactState, WRENCH_TOPIC: WrenchStamped,
               TRANSITION_TOPIC: Transition}
    records: dict = {"phases": [], "contacts": [], "wrenches": [], "transitions": []}
    counts: dict[str, int] = collections.Counter()
    for seq, message in enumerate(read_messages(path)):
        if message.topic not in expected:
            continue
        if message.type_name and message.type_name != expected[message.topic]:
            raise MissingChannelError(f"{path}: {message.topic} holds {message.type_name}, not "
                                      f"{expected[message.topic]}; record the topic the graph publishes")
        msg = deserialize_message(message.data, classes[message.topic])
        t = _seconds(msg.header.stamp)
        counts[message.topic] += 1
        if message.topic == PHASE_TOPIC:
            records["phases"].append(PhaseRecord(t, int(msg.primitive), str(msg.phase), seq))
        elif message.topic == CONTACTS_TOPIC:
            if not len(msg.body_names) == len(msg.robot_links) == len(msg.normal_force):
                raise MissingChannelError(f"{path}: a {CONTACTS_TOPIC} message at {t:.3f} s has "
                                          f"{len(msg.body_names)} bodies, {len(msg.robot_links)} links and "
                                          f"{len(msg.normal_force)} forces; they must pair up")
            pairs = [ContactPair(b, link, float(f)) for b, link, f in zip(msg.body_names, msg.robot_links,
                                                                          msg.normal_force)]
            records["contacts"].append(ContactRecord(t, pairs, seq))
        elif message.topic == WRENCH_TOPIC:
            f, q = msg.wrench.force, msg.wrench.torque
            records["wrenches"].append(WrenchRecord(t, f.x, f.y, f.z, q.x, q.y, q.z, seq))
        else:
            records["transitions"].append(TransitionRecord(t, int(msg.action.primitive), bool(msg.grasp_success),
                                                           float(msg.max_force), bool(msg.contact_stop), seq))
    missing = [topic for topic in CONTACT_CHANNELS if not counts[topic]]
    if missing:
        reasons = "; ".join(f"{topic} ({CONTACT_CHANNELS[topic][0]}: {CONTACT_CHANNELS[topic][1]})"
                            for topic in missing)
        raise MissingChannelError(f"{path} has no messages on {reasons}. Record a simulated run with these "
                                  "topics (executor_node record_topics, or an in-process run whose steps "
                                  "carry traces)")
    records["counts"] = dict(counts)
    records["complete"] = is_complete(path)
    return records


def _cell_defaults() -> tuple[float, float, float, str]:
    """(contact limit N, push limit N, control period s, where from): the executor's limits as
    config/sim_cell.yaml sets them (ExecutorConfig's defaults where it does not) and 1 / sim_node's
    wrench rate; the contact check's defaults without a config folder."""
    from .contact_check import CONTROL_PERIOD_S, DEFAULT_CONTACT_LIMIT_N, DEFAULT_PUSH_LIMIT_N
    try:
        from vpg_perception.cell_config import find_config_dir, read_node_parameters

        from .config import ExecutorConfig, executor_parameters
        folder = find_config_dir()
        executor = ExecutorConfig.from_parameters(executor_parameters(folder))
        rate = float(read_node_parameters(folder / "sim_cell.yaml", "sim_node").get("wrench_rate_hz", 0.0) or 0.0)
    except (FileNotFoundError, ValueError, TypeError) as error:
        LOG.info("no usable cell config (%s): the check's default limits apply", error)
        return DEFAULT_CONTACT_LIMIT_N, DEFAULT_PUSH_LIMIT_N, CONTROL_PERIOD_S, "built-in"
    return (float(executor.contact_force_limit_n), float(executor.push_force_limit_n),
            1.0 / rate if rate > 0 else CONTROL_PERIOD_S, "sim_cell.yaml's executor_node")


def format_contacts(report, path: str, complete: bool) -> str:
    d = report.to_dict()
    lines = [f"bag:         {path}" + ("" if complete else "   (truncated: read up to the last whole chunk)"),
             f"checked:     {d['grasps_checked']} grasps, {d['pushes_checked']} pushes"
             + (f" ({d['incomplete']} cut off by the end of the bag)" if d["incomplete"] else ""),
             f"rule:        grasps: objects other than the target <= {report.contact_limit_n:g} N before the jaws "
             f"close; pushes: |F| <= {report.push_limit_n:g} N; a run past a limit counts when it lasts more "
             f"than {report.period_s * 1e3:.1f} ms (+{report.tolerance_s * 1e3:.1f} ms stamp slack)",
             *([f"clock:       restarts {report.segments - 1} time(s) (an in-process evaluation restarts it every "
                f"run): {report.segments} segments, each checked on its own; times are stamps of their segment"]
               if report.segments > 1 else []),
             f"max force:   neighbour {d['max_neighbour_force_n']:.1f} N, target {d['max_target_force_n']:.1f} N, "
             f"push {d['max_push_force_n']:.1f} N (any duration)"]
    if d["unsampled"]:
        lines.append(f"warning:     no samples in the checked phases of primitives {d['unsampled']} "
                     "(refused before moving, or a gap in the recording)")
    if report.violations:
        lines.append(f"violations:  {len(report.violations)}")
        for v in report.violations:
            where = f"{v.body} ({', '.join(v.links)})" if v.body else "wrench |F|"
            segment = f" (segment {v.segment})" if report.segments > 1 else ""
            lines.append(f"  t={v.time_s:.3f} s{segment}  {v.primitive} #{v.primitive_index}  {v.kind:<10}  {where}  "
                         f"peak {v.peak_force_n:.1f} N for {v.duration_s * 1e3:.1f} ms ({v.samples} samples) "
                         f"from {v.phase}")
    lines.append("result:      " + ("no collisions" if report.ok else "COLLISIONS"))
    return "\n".join(lines)


def contacts_main(argv: list[str] | None = None) -> int:
    from .contact_check import check_contacts
    contact, push, period, source = _cell_defaults()
    parser = argparse.ArgumentParser(
        prog="vpg bag contacts",
        description="Issue 14's 'no collisions' recomputed from a simulated run's bag: no grasp touches an object "
                    "other than its target past the contact limit before its jaws close, and no push passes the "
                    "push force limit, each for more than one control period. Exit 0 clean, 1 collisions, "
                    "2 no such file, not a bag, or a channel missing.")
    parser.add_argument("file", help="a .mcap bag of a simulated run (bags/<run>.mcap)")
    parser.add_argument("--contact-limit", type=float, default=contact, metavar="N",
                        help=f"grasp contact limit, newtons (default {contact:g}: {source} contact_force_limit_n)")
    parser.add_argument("--push-limit", type=float, default=push, metavar="N",
                        help=f"push force limit, newtons (default {push:g}: {source} push_force_limit_n)")
    parser.add_argument("--period", type=float, default=period, metavar="S",
                        help=f"control period, seconds (default {period:g}: 1 / sim_node's wrench rate)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    args = parser.parse_args(argv)
    if not (args.contact_limit > 0 and args.push_limit > 0 and args.period > 0):
        parser.error("--contact-limit, --push-limit and --period must be positive")
    try:
        records = read_contact_records(args.file)
    except (FileNotFoundError, NotMcapError, MissingChannelError) as error:
        print(f"vpg bag contacts: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"vpg bag contacts: cannot read {args.file}: {error}", file=sys.stderr)
        return 2
    report = check_contacts(records["phases"], records["contacts"], records["wrenches"], records["transitions"],
                            contact_limit_n=args.contact_limit, push_limit_n=args.push_limit, period_s=args.period)
    if args.json:
        out = {"path": str(args.file), "complete": records["complete"], "messages": records["counts"],
               **report.to_dict()}
        print(json.dumps(out, indent=2))
    else:
        print(format_contacts(report, str(args.file), records["complete"]))
    return 0 if report.ok else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vpg bag info", description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("file", help="a .mcap bag (bags/<run>.mcap)")
    parser.add_argument("--json", action="store_true", help="print a machine-readable summary")
    parser.add_argument("--bandwidth", action="store_true",
                        help="also each topic's bytes and MB/s over the bag's duration (reads every message)")
    args = parser.parse_args(argv)
    try:
        info = bag_info(args.file)
        if args.bandwidth:
            info = add_bandwidth(info)
    except NotMcapError as error:
        print(f"vpg bag info: {error}", file=sys.stderr)
        return 1
    except FileNotFoundError as error:
        print(f"vpg bag info: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"vpg bag info: cannot read {args.file}: {error}", file=sys.stderr)
        return 1
    print(json.dumps(info, indent=2) if args.json else format_info(info))
    return 0


if __name__ == "__main__":
    sys.exit(main())
