"""Routing between the flight controller link and the ground-station links, mavlink-router style.

Sans-I/O: :class:`Router` learns on which link each (system id, component id) has been seen and
answers, for a frame arriving on one link, which other links must get it. Rules (the MAVLink routing
guide, as mavlink-router applies them):

* a broadcast (no target, or target system 0) goes to every other link;
* a message for system S, component 0 goes to every other link where system S has been seen;
* a message for (S, C) goes to every other link where (S, C) has been seen;
* a target never seen anywhere goes to every other link (a ground station that has not spoken yet,
  such as QGroundControl on ``udpout``, must still get its answers);
* a frame never goes back to the link it came from, and is forwarded as received (never re-encoded),
  so the flight controller's heartbeat reaches QGroundControl untouched.

Frames addressed to the companion's own component (its system id, component 191) are for the
companion only: the caller checks :meth:`Router.is_for_component` and does not forward those.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["Router"]


class Router:
    """Where each frame goes.

    Parameters
    ----------
    links
        Names of every link, in the order frames should be sent.
    """

    def __init__(self, links: Iterable[str]) -> None:
        self._links = tuple(links)
        self._components: dict[tuple[int, int], set[str]] = {}
        self._systems: dict[int, set[str]] = {}
        self._all_but: dict[str, tuple[str, ...]] = {
            name: tuple(n for n in self._links if n != name) for name in self._links
        }

    @property
    def links(self) -> tuple[str, ...]:
        """The link names."""
        return self._links

    def learn(self, link: str, system_id: int, component_id: int) -> None:
        """Record that (system_id, component_id) talks on ``link``."""
        key = (system_id, component_id)
        seen = self._components.get(key)
        if seen is None:
            self._components[key] = {link}
            self._systems.setdefault(system_id, set()).add(link)
        elif link not in seen:
            seen.add(link)
            self._systems.setdefault(system_id, set()).add(link)

    def seen_on(self, system_id: int, component_id: int = 0) -> frozenset[str]:
        """Links where the system (component 0: any of its components) has been seen."""
        if component_id == 0:
            return frozenset(self._systems.get(system_id, ()))
        return frozenset(self._components.get((system_id, component_id), ()))

    def destinations(self, source: str, target_system: int, target_component: int) -> tuple[str, ...]:
        """The links (other than ``source``) a frame with these target ids must be sent to."""
        others = self._all_but[source]
        if target_system == 0:
            return others
        if target_component == 0:
            known = self._systems.get(target_system)
        else:
            known = self._components.get((target_system, target_component))
        if not known:
            return others
        return tuple(n for n in others if n in known)

    @staticmethod
    def is_for_component(target_system: int, target_component: int, own_system: int, own_component: int) -> bool:
        """Whether a frame with these target ids is addressed to exactly our component."""
        return target_system == own_system and target_component == own_component and own_system != 0
