"""Argument choices that are looked up only when argparse needs them, so that building the parser
(every `vrc` start, `vrc --help`, `vrc check`) does not import the servo layer and NumPy.

Give such an argument a ``metavar``: without one argparse lists the choices while building it.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence


class LawNames(Sequence):
    """The ``--control`` spellings of :class:`vrc.controller.servo.ControlLaw`, resolved on
    first use (a membership test or the help text)."""

    def _names(self) -> list[str]:
        from vrc.controller.servo import ControlLaw

        return [law.value for law in ControlLaw]

    def __getitem__(self, index):
        return self._names()[index]

    def __len__(self) -> int:
        return len(self._names())

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __contains__(self, value: object) -> bool:
        return value in self._names()


LAWS = LawNames()
