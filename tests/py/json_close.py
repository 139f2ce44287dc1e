"""Compare two JSON documents of one analysis made by two builds (x86-64 and ARM64 under
qemu): the same keys, lists of the same length, equal strings, booleans and integers, and
floats within a relative 1e-9 (an absolute 1e-12 near zero). Exit 1 with every difference
listed, at most 40.

    python3 tests/py/json_close.py A.json B.json
"""

import json
import math
import sys

REL, ABS = 1e-9, 1e-12


def diffs(a, b, path="$"):
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        if a is not b and a != b:
            yield f"{path}: {a!r} != {b!r}"
    elif isinstance(a, int) and isinstance(b, int):
        if a != b:
            yield f"{path}: count {a} != {b}"
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)):
        if not math.isclose(a, b, rel_tol=REL, abs_tol=ABS) and not (
            math.isnan(a) and math.isnan(b)
        ):
            yield f"{path}: {a!r} != {b!r} (relative {abs(a - b) / max(abs(a), abs(b)):.3g})"
    elif isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                yield f"{path}.{k}: only in {'the first' if k in a else 'the second'}"
            else:
                yield from diffs(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield f"{path}: {len(a)} items != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            yield from diffs(x, y, f"{path}[{i}]")
    elif type(a) is not type(b) or a != b:
        yield f"{path}: {a!r} != {b!r}"


def main():
    with open(sys.argv[1]) as f:
        a = json.load(f)
    with open(sys.argv[2]) as f:
        b = json.load(f)
    found = list(diffs(a, b))
    for d in found[:40]:
        print(d)
    if found:
        print(f"{len(found)} difference(s) between {sys.argv[1]} and {sys.argv[2]}")
        sys.exit(1)
    print(f"equal: {sys.argv[1]} and {sys.argv[2]}")


if __name__ == "__main__":
    main()
