"""Error types. Every error caused by bad input names the file and/or field it concerns.

All derive from :class:`JaxnavError`, itself a ``ValueError``, so callers can catch either. The
command line turns a ``JaxnavError`` into one line on stderr and exit status 2.
"""

from __future__ import annotations

import os


class JaxnavError(ValueError):
    """Bad input. ``str(err)`` reads ``"<file>: <field>: <problem>"`` with the parts that are known."""

    def __init__(self, problem: str, *, file: str | os.PathLike | None = None,
                 field: str | None = None):
        self.problem = problem
        self.file = None if file is None else os.fspath(file)
        self.field = field
        super().__init__(self._format())

    def _format(self) -> str:
        parts = [p for p in (self.file, self.field) if p]
        return ": ".join([*parts, self.problem])

    def __str__(self) -> str:  # keep in sync if attributes are changed after construction
        return self._format()


class MapFormatError(JaxnavError):
    """A map file (.map, .scen, ROS YAML/PGM, .npy) or occupancy array is malformed."""


class ScenarioError(JaxnavError):
    """A ``jaxnav-scenario/1`` file or scenario object is invalid."""


class ConfigError(JaxnavError):
    """A planner configuration, parameter set or sweep TOML is invalid."""


class PlanningError(JaxnavError):
    """A planning query is invalid (start/goal outside the map or blocked).

    An unreachable goal is *not* an error: ``plan`` returns a result with ``found=False``.
    """
