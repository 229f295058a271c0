#!/usr/bin/env python3
"""Write the shipped packed test cases (vpg_sim_bridge/packed_cases/packed-<family>-<k>.txt).

Each file is ``packed_scenes.packed_scene`` for one (family, seed) below, in config/sim_cell.yaml's
workspace, written in the upstream test-case format (``test_cases.write_test_case``) against the
package's own frame fit, so a file stays one fixed scene whatever the generator does later.
Run once from the repository root: ``.venv/bin/python scripts/make_packed_cases.py``; ``--check``
only compares the shipped files with what it would write (exit 1 on a difference).
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile

from vpg_perception.cell_config import find_config_dir, load_cell_config
from vpg_sim_bridge.objects import VENDORED_OBJECTS_DIR
from vpg_sim_bridge.packed_scenes import packed_scene
from vpg_sim_bridge.test_cases import FRAME_FIT_FILE, load_frame_fit, packed_cases_dir, write_test_case

# (family, seed) per file, k counting within a family; chosen to cover the families' shapes: a 3x3
# and a 2x2 cube grid, five planks, three long blocks, a mixed pack of planks, cubes and a long
# block, three planks with a cylinder and a cube apart, and a 2x3 locked grid of long blocks
# (docs/packed_scenes.md: what each admits). New cases go at the end: k counts within a family, and
# the files already shipped must stay as they are.
CASES = (("cube_grid", 4), ("cube_grid", 2), ("plank_row", 4), ("long_blocks", 0), ("mixed", 0),
         ("pack_with_clutter", 2), ("locked_grid", 0))


def case_files() -> list[tuple[str, str, int]]:
    """(file name, family, seed) of every shipped packed case."""
    counts: dict[str, int] = {}
    files = []
    for family, seed in CASES:
        k = counts.get(family, 0)
        counts[family] = k + 1
        files.append((f"packed-{family}-{k:02d}.txt", family, seed))
    return files


def write_all(out: pathlib.Path) -> list[pathlib.Path]:
    workspace = load_cell_config(find_config_dir() / "sim_cell.yaml").workspace
    fit = load_frame_fit(VENDORED_OBJECTS_DIR / FRAME_FIT_FILE)
    out.mkdir(parents=True, exist_ok=True)
    return [write_test_case(packed_scene(workspace, seed, family), out / name, fit)
            for name, family, seed in case_files()]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=pathlib.Path, default=packed_cases_dir(),
                        help="folder to write (default: the package's packed_cases/)")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 when a shipped file differs from what would be written")
    args = parser.parse_args(argv)
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            written = write_all(pathlib.Path(tmp))
            differing = [p.name for p in written
                         if not (args.out / p.name).is_file() or (args.out / p.name).read_bytes() != p.read_bytes()]
        if differing:
            print(f"make_packed_cases: differ from {args.out}: {', '.join(differing)}; rerun without --check",
                  file=sys.stderr)
            return 1
        print(f"make_packed_cases: {len(written)} files in {args.out} are current", file=sys.stderr)
        return 0
    for path in write_all(args.out):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
