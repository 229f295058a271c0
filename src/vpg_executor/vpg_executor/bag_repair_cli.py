"""``vpg bag repair FILE [-o OUT] [--force | --in-place]``: a complete copy of a bag whose recorder was killed.

A bag cut by a kill has no summary or footer, so mcap's indexed reader and rosbags refuse it. The
copy holds every message up to the bag's last whole chunk, with the summary, Statistics and footer
those readers need. OUT defaults to FILE with ``.repaired.mcap`` in place of ``.mcap``; an existing
OUT is replaced only with --force, and FILE itself only with --in-place (the copy is written under a
temporary name first, so a failure leaves FILE as it was).
Exit codes: 0 copy written, 1 FILE is not an MCAP file or cannot be read, 2 bad arguments (FILE
missing, OUT exists, OUT is FILE, OUT's directory missing).
"""
from __future__ import annotations

import argparse
import pathlib
import sys

from .recorder import NotMcapError, repair


def default_output(path: pathlib.Path) -> pathlib.Path:
    stem = path.name[:-len(".mcap")] if path.name.endswith(".mcap") else path.name
    return path.with_name(f"{stem}.repaired.mcap")


def format_report(src: pathlib.Path, report) -> str:
    if report.input_complete and report.stop_reason is None:
        state = "the input was complete (it had its footer)"
    elif report.unreadable_tail_bytes:
        state = (f"the input was cut: its last {report.unreadable_tail_bytes} bytes hold no whole record and "
                 f"were left out: {report.stop_reason}")
    else:
        state = f"the input ends without a footer: {report.stop_reason}"
    lines = [f"repaired {src} -> {report.path}: {report.messages} messages", f"  {state}"]
    for topic in sorted(report.topics):
        lines.append(f"  {topic}  {report.topics[topic]}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vpg bag repair", description=__doc__.splitlines()[0].split(": ", 1)[1])
    parser.add_argument("file", type=pathlib.Path, help="the bag to repair (bags/<run>.mcap)")
    parser.add_argument("-o", "--output", type=pathlib.Path, default=None,
                        help="where to write the complete copy (default: FILE with .repaired.mcap)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--force", action="store_true", help="replace OUT if it exists (never FILE itself)")
    mode.add_argument("--in-place", action="store_true", help="replace FILE with its repaired copy")
    args = parser.parse_args(argv)
    if args.in_place and args.output is not None:
        print("vpg bag repair: --in-place writes over FILE; leave out -o OUT, or drop --in-place", file=sys.stderr)
        return 2
    src: pathlib.Path = args.file
    out = src if args.in_place else (args.output or default_output(src))
    try:
        report = repair(src, out, overwrite=args.force, replace_input=args.in_place)
    except NotMcapError as error:
        print(f"vpg bag repair: {error}; nothing written", file=sys.stderr)
        return 1
    except (FileNotFoundError, FileExistsError) as error:
        print(f"vpg bag repair: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"vpg bag repair: cannot read {src} or write {out}: {error}", file=sys.stderr)
        return 1
    print(format_report(src, report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
