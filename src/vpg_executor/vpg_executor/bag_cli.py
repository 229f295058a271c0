"""``vpg bag info FILE [--json]``: topics, types, message counts and duration of a recorded bag.

A cleanly closed bag is summarised from its Statistics record; a bag without footer (recorder
killed) is scanned up to its last complete chunk and reported as truncated (``vpg bag repair``
makes a complete copy). Exit codes: 0 summarised, 1 not an MCAP file, 2 no such file.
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


def format_info(info: dict) -> str:
    lines = [f"bag:       {info['path']}" + ("" if info["complete"] else
                                                "   (truncated: no footer, read up to the last chunk; "
                                                "`vpg bag repair` writes a complete copy)"),
             f"messages:  {info['message_count']}", f"duration:  {info['duration_s']:.3f} s", "topics:"]
    width = max([len(t["topic"]) for t in info["topics"]] + [5])
    for topic in info["topics"]:
        lines.append(f"  {topic['topic']:<{width}}  {topic['count']:>7}  {topic['type']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vpg bag info", description=__doc__.splitlines()[0])
    parser.add_argument("file", help="a .mcap bag (bags/<run>.mcap)")
    parser.add_argument("--json", action="store_true", help="print a machine-readable summary")
    args = parser.parse_args(argv)
    try:
        info = bag_info(args.file)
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
