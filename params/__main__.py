"""``python -m params``: print the default parameter set as a ``.parm`` file.

``python -m params --markdown`` prints the README's parameter table instead.
"""

from __future__ import annotations

import argparse
import sys

from params.definitions import PARAMS
from params.files import format_parm
from params.values import ParamValues


def markdown_table() -> str:
    """The parameter table as Markdown, one row a parameter."""
    rows = ["| name | default | range | unit | description |", "|---|---|---|---|---|"]
    for spec in PARAMS:
        default = f"{int(spec.default)}" if spec.type.is_integer else f"{spec.default:g}"
        choices = "; ".join(f"{k} {v}" for k, v in spec.choices.items())
        desc = f"{spec.description} ({choices})" if choices else spec.description
        rows.append(f"| `{spec.name}` | {default} | {spec.minimum:g} .. {spec.maximum:g} | {spec.units} | {desc} |")
    return "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Print the defaults; return the exit status."""
    parser = argparse.ArgumentParser(prog="python -m params", description=__doc__)
    parser.add_argument("--markdown", action="store_true", help="print the README table instead")
    args = parser.parse_args(argv)
    if args.markdown:
        sys.stdout.write(markdown_table())
    else:
        values = ParamValues(PARAMS)
        sys.stdout.write("# Default parameters (python -m params); edit and load with --params FILE\n")
        sys.stdout.write(format_parm(values, PARAMS))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
