"""Building the control period's records (NamedTuples) without their generated ``__new__``.

``new_record(Record, (a, b, ...))`` is ``Record(a, b, ...)`` for a NamedTuple: it builds the tuple
directly, skipping the Python-level ``__new__`` that ``typing.NamedTuple`` generates to bind the
arguments. On CPython 3.11 that saves about 0.17 us a record, and a control period builds half a
dozen (its internals, memory, command, output, the supervisor's goal, the maneuvering step, and a
constraint per zone near the vessel); ``scripts/bench_guidance.py`` measured 1.5 us a period in all.
The fields are not matched by name or counted, so every call passes all of them, in order (the
record's defaults included); the tests compare the records with ones built the ordinary way.
"""

from __future__ import annotations

__all__ = ["new_record"]

new_record = tuple.__new__
