"""``python -m params``: print the default parameter set as a ``.parm`` file.

``python -m params --markdown`` prints the README's parameter table instead.
"""

from __future__ import annotations

import argparse
import sys

from params.definitions import AUTOPILOT_SPECS, COMPANION_SPECS, GUIDANCE_SPECS, PX4_SPECS, SIM_SPECS
from params.files import format_parm
from params.spec import ParamSpec
from params.values import ParamValues

#: The table in sections: who reads each group.
SECTIONS: tuple[tuple[str, tuple[ParamSpec, ...]], ...] = (
    ("Guidance (companion, component 191): NSB_, SUP_, MAN_", GUIDANCE_SPECS),
    ("Companion service (component 191): OUT_, COMP_", COMPANION_SPECS),
    ("Simulator: SIM_", SIM_SPECS),
    ("Simulated autopilot, ArduPilot Rover names (nsb-sim default)", AUTOPILOT_SPECS),
    ("Simulated autopilot, PX4 names (nsb-sim --autopilot px4)", PX4_SPECS),
)


def markdown_table() -> str:
    """The parameter table as Markdown: a heading and a table per section, one row a parameter."""
    rows: list[str] = []
    for title, specs in SECTIONS:
        rows += [f"**{title}**", "", "| name | default | range | unit | description |", "|---|---|---|---|---|"]
        for spec in specs:
            default = f"{int(spec.default)}" if spec.type.is_integer else f"{spec.default:g}"
            choices = "; ".join(f"{k} {v}" for k, v in spec.choices.items())
            desc = f"{spec.description} ({choices})" if choices else spec.description
            desc = desc.replace("|", "/")
            rows.append(f"| `{spec.name}` | {default} | {spec.minimum:g} .. {spec.maximum:g} | {spec.units} | {desc} |")
        rows.append("")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    """Print the defaults; return the exit status."""
    parser = argparse.ArgumentParser(prog="python -m params", description=__doc__)
    parser.add_argument("--markdown", action="store_true", help="print the README table instead")
    args = parser.parse_args(argv)
    if args.markdown:
        sys.stdout.write(markdown_table())
    else:
        sys.stdout.write("# Default parameters (python -m params), MAVProxy .parm format: NAME VALUE\n")
        for title, specs in SECTIONS:
            sys.stdout.write(f"\n# --- {title}\n")
            sys.stdout.write(format_parm(ParamValues(specs), specs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
