"""Are two results tables the same, every column bit for bit?

    python tools/same_table.py BEFORE/results.csv AFTER/results.csv

Compares the two CSV files row by row (same row order, as ``pom-study run`` sorts them) and
column by column, each cell as the text the run wrote, so a float equal only after rounding
is a difference. The columns that cannot be equal between two runs are left out and named:
``wall_ms`` and ``gpu_ms`` (timings) and ``git_commit`` (the checkout's commit). Prints one
line per column that differs, with the count of cells and the first row; exit 0 when every
compared column is the same, 1 otherwise, 2 on a file that is missing or not a table.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

NOT_COMPARED = ("wall_ms", "gpu_ms", "git_commit")


def read(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty, expected a results table with a header row")
    return rows[0], rows[1:]


def compare(before: Path, after: Path) -> list[str]:
    """One line per difference (an empty list: the same table)."""
    head_a, rows_a = read(before)
    head_b, rows_b = read(after)
    out = []
    if head_a != head_b:
        out.append(f"columns differ: {sorted(set(head_a) ^ set(head_b)) or 'order'}")
    if len(rows_a) != len(rows_b):
        out.append(f"rows: {len(rows_a)} before, {len(rows_b)} after")
    for col in head_a:
        if col in NOT_COMPARED or col not in head_b:
            continue
        i, j = head_a.index(col), head_b.index(col)
        diff = [k for k, (ra, rb) in enumerate(zip(rows_a, rows_b, strict=False))
                if ra[i] != rb[j]]
        if diff:
            k = diff[0]
            out.append(f"{col}: {len(diff)} cells differ; first at row {k + 1}: "
                       f"{rows_a[k][i]!r} before, {rows_b[k][j]!r} after")
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    try:
        lines = compare(Path(argv[0]), Path(argv[1]))
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for line in lines:
        print(line)
    n_rows = len(read(Path(argv[0]))[1])
    print(f"{'the same' if not lines else 'DIFFERENT'}: {n_rows} rows, every column but "
          f"{', '.join(NOT_COMPARED)} compared as written")
    return 0 if not lines else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
