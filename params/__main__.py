"""``python -m params [PROGRAM]``: print the default parameters as a ``.parm`` file.

``PROGRAM`` chooses whose parameters: ``companion`` (what ``nsb-companion --params FILE`` accepts: the
guidance and companion groups; the starting point for a boat's own file), ``sim`` (what ``nsb-sim --param``
accepts: the simulator's ``SIM_`` group and the simulated ArduPilot's names), ``sim-px4`` (the same with PX4
names, ``nsb-sim --autopilot px4``) or ``all`` (the default: every section, each headed by who reads it; no
one program accepts all of it). ``python -m params --markdown`` prints the README's parameter table instead.
"""

from __future__ import annotations

import argparse
import sys

from params.definitions import AUTOPILOT_SPECS, COMPANION_SPECS, GUIDANCE_SPECS, PX4_SPECS, SIM_SPECS
from params.files import format_parm
from params.spec import ParamSpec
from params.values import ParamValues

_GUIDANCE = ("Guidance (companion, component 191): NSB_, SUP_, MAN_", GUIDANCE_SPECS)
_COMPANION = ("Companion service (component 191): OUT_, COMP_", COMPANION_SPECS)
_SIM = ("Simulator: SIM_", SIM_SPECS)
_ARDUPILOT = ("Simulated autopilot, ArduPilot Rover names (nsb-sim default)", AUTOPILOT_SPECS)
_PX4 = ("Simulated autopilot, PX4 names (nsb-sim --autopilot px4)", PX4_SPECS)

#: The table in sections: who reads each group.
SECTIONS: tuple[tuple[str, tuple[ParamSpec, ...]], ...] = (_GUIDANCE, _COMPANION, _SIM, _ARDUPILOT, _PX4)

#: The sections each program accepts, and how it takes them.
PROGRAMS: dict[str, tuple[str, tuple[tuple[str, tuple[ParamSpec, ...]], ...]]] = {
    "companion": ("nsb-companion --params FILE", (_GUIDANCE, _COMPANION)),
    "sim": ("nsb-sim --param NAME=VALUE", (_SIM, _ARDUPILOT)),
    "sim-px4": ("nsb-sim --autopilot px4 --param NAME=VALUE", (_SIM, _PX4)),
    "all": ("no one program: each reads its own sections (python -m params companion | sim | sim-px4)", SECTIONS),
}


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


def parm_text(program: str = "all") -> str:
    """The defaults of ``program`` (a key of :data:`PROGRAMS`) as ``.parm`` text, with a header naming the reader."""
    reader, sections = PROGRAMS[program]
    parts = [f"# Default parameters (python -m params {program}), MAVProxy .parm format: NAME VALUE\n# For: {reader}\n"]
    for title, specs in sections:
        parts.append(f"\n# --- {title}\n")
        parts.append(format_parm(ParamValues(specs), specs))
    return "".join(parts)


def main(argv: list[str] | None = None) -> int:
    """Print the defaults; return the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m params", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "program",
        nargs="?",
        default="all",
        choices=tuple(PROGRAMS),
        help="whose parameters (default all); 'companion' is the file nsb-companion --params accepts",
    )
    parser.add_argument("--markdown", action="store_true", help="print the README table instead")
    args = parser.parse_args(argv)
    if args.markdown:
        sys.stdout.write(markdown_table())
    else:
        sys.stdout.write(parm_text(args.program))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
