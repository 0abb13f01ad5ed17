"""``pom-study cache``: inspect or clear the content-keyed cache."""

from __future__ import annotations

import argparse

HELP = ("inspect or clear the content-keyed cache: `clear` deletes the cache's "
        "own entries only, in a folder carrying its marker, while no run uses it")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=("info", "clear"), help="what to do")


def run(args: argparse.Namespace) -> int:
    from study.core.cache import MARKER, Cache

    cache = Cache(args.cache_dir)
    if args.action == "info":
        info = cache.info()
        other = cache.foreign_files()
        note = (f"; {len(other)} files that are not cache entries (e.g. {other[0]})"
                if other else "")
        if cache.root.is_dir() and not cache.marker.exists():
            note += f"; no {MARKER} marker: not made by pom-study, or from before the marker"
        if not info:
            print(f"cache {cache.root}: empty{note}")
            return 0
        total = sum(v["bytes"] for v in info.values())
        print(f"cache {cache.root}: {total / 1e6:.1f} MB{note}")
        for kind, v in info.items():
            print(f"  {kind:<14} {v['entries']:>6} entries {v['bytes'] / 1e6:>9.1f} MB")
        return 0
    if not cache.root.exists():
        print(f"cache {cache.root}: does not exist, nothing to clear")
        return 0
    done = cache.clear()
    kept = (f"; kept {len(done.kept)} files that are not cache entries (e.g. {done.kept[0]})"
            if done.kept else "")
    print(f"cache {cache.root}: removed {done.removed} files{kept}")
    return 0
