"""`python -m firmware_protocol gen|check`: regenerate, or verify, the files generated from the native table.

gen    writes c/sfp_packets.h, c/sfp_vectors.h, vectors/vectors.json and README.md's packet tables.
check  exits 1 (listing the files) when any of them differs from a fresh render, or when the table or
       the packet classes break the rules of spec.py; 0 otherwise.
"""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m firmware_protocol", description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("gen", "check"))
    args = parser.parse_args(argv)

    from firmware_protocol.native import gen
    from firmware_protocol.native.spec import check_table

    problems = check_table()
    if problems:
        for p in problems:
            print(f"table: {p}", file=sys.stderr)
        return 1
    if args.action == "gen":
        for path in gen.write_all():
            print(f"wrote {path}")
        return 0
    stale = gen.stale()
    for path in stale:
        print(f"stale: {path} (run: python -m firmware_protocol gen)", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
