"""``python -m mavlink_sim`` / ``nsb-sim``: see :mod:`mavlink_sim.app`."""

from __future__ import annotations

from mavlink_sim.app import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
