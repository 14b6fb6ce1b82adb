"""The ``multipoint-ctrl`` command: the paper's experiment, the Fig. 2 table and demos.

Subcommands:
  cases       print the Fig. 2 table (seven-link arm: under-constrained, over-constrained, singular)
"""

from __future__ import annotations

import argparse
import json
import sys


def _cmd_cases(args) -> int:
    from .experiments import fig2_cases, format_fig2_table
    cases = fig2_cases()
    if args.json:
        print(json.dumps([c.as_dict() for c in cases], indent=2))
    else:
        print("Fig. 2: seven-link planar arm, every point C* = diag(0.05, 0.01, 0.01), world axes")
        print(format_fig2_table(cases))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="multipoint-ctrl", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("cases", help="print the Fig. 2 table of the three constraint cases")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_cmd_cases)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
