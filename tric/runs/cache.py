"""The data-set and fit cache: ``python -m tric.runs.cache [--dir DIR] [list | prune --max-gb G | clear]``.

Every data seed, scene set or demonstrations file adds a data set (``dataset-<key>.pt``, about
80 MB for the defaults) and, with ``train.cache=true``, every distinct fit a ``fit-<key>.pt``
under ``data.cache_dir`` (default ``.cache/tric``). Nothing is ever reused wrongly (the key
covers everything that made an entry), but nothing is removed on its own either:

* ``list`` prints the entries, newest use first, and the total;
* ``prune --max-gb G`` removes the least recently used entries until at most G GB remain
  (reading an entry counts as a use), and the temporary files of killed writes;
* ``clear`` removes every entry.

An entry being built is locked (``<entry>.lock``, :class:`tric.core.fileio.file_lock`); pruning
takes that lock too, so it never removes an entry another run is writing or reading.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tric.core.fileio import clean_stale_temps, file_lock

PATTERNS = ("dataset-*.pt", "fit-*.pt")


def entries(cache_dir) -> list[tuple[Path, int, float]]:
    """``(path, bytes, last use)`` of every cache entry, most recently used first."""
    root = Path(cache_dir)
    out = []
    for pat in PATTERNS:
        for p in root.glob(pat):
            try:
                st = p.stat()
            except OSError:
                continue
            out.append((p, st.st_size, st.st_mtime))
    return sorted(out, key=lambda e: -e[2])


def prune(cache_dir, max_bytes: int) -> list[Path]:
    """Remove least recently used entries until the total is at most ``max_bytes``; returns the removed."""
    clean_stale_temps(cache_dir)
    ents = entries(cache_dir)
    total = sum(e[1] for e in ents)
    removed = []
    for p, size, _ in reversed(ents):
        if total <= max_bytes:
            break
        with file_lock(p.with_name(p.name + ".lock")):
            try:
                p.unlink()
            except FileNotFoundError:
                continue
        p.with_name(p.name + ".lock").unlink(missing_ok=True)
        total -= size
        removed.append(p)
    return removed


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m tric.runs.cache", description="list or prune the tric data/fit cache")
    ap.add_argument("--dir", default=".cache/tric", help="the cache folder (data.cache_dir)")
    sub = ap.add_subparsers(dest="cmd")
    sub.add_parser("list")
    pr = sub.add_parser("prune")
    pr.add_argument("--max-gb", type=float, required=True)
    sub.add_parser("clear")
    args = ap.parse_args(argv)
    root = Path(args.dir)
    if not root.is_dir():
        print(f"error: {root}: no such cache folder", file=sys.stderr)
        sys.exit(2)
    if args.cmd in (None, "list"):
        ents = entries(root)
        for p, size, used in ents:
            print(f"{size / 1e6:10.1f} MB  {time.strftime('%Y-%m-%d %H:%M', time.localtime(used))}  {p.name}")
        print(f"{len(ents)} entries, {sum(e[1] for e in ents) / 1e9:.2f} GB in {root}")
        return
    if args.cmd == "prune" and not args.max_gb >= 0:
        print(f"error: --max-gb {args.max_gb}: expected a number >= 0", file=sys.stderr)
        sys.exit(2)
    removed = prune(root, 0 if args.cmd == "clear" else int(args.max_gb * 1e9))
    print(f"removed {len(removed)} entries; {sum(e[1] for e in entries(root)) / 1e9:.2f} GB left in {root}")


if __name__ == "__main__":
    main()
