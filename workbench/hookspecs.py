"""Every hook a workbench plugin can implement.

A plugin is a module or object with functions decorated by
``@workbench.hookimpl`` whose names match the specs below. Install it as a
distribution with an entry point in the ``workbench`` group::

    [project.entry-points.workbench]
    myplugin = "myplugin"

Each hook receives a ``register`` callback; call it once per object you
provide. Built-in stages register through exactly these hooks.
"""

from __future__ import annotations

import pluggy

API_VERSION = 1
"""Version of this hook and artifact API. A plugin may declare
``WORKBENCH_API = 1`` at module level; a different value is refused at load."""

hookspec = pluggy.HookspecMarker("workbench")


@hookspec
def workbench_register_readers(register):
    """Register part-file readers.

    Call ``register(workbench.api.Reader(...))`` for each reader. A reader's
    ``read(path, params)`` returns a :class:`workbench.model.Mesh` and raises
    :class:`workbench.errors.ReaderError` (one line, naming the place) for bad input.
    """


@hookspec
def workbench_register_stages(register):
    """Register pipeline stage implementations.

    Call ``register(workbench.api.Stage(kind=..., name=..., run=..., ...))``.
    ``kind`` is one of :data:`workbench.api.KINDS`; ``run(inputs, params,
    progress)`` returns the artifact the kind provides.
    """


@hookspec
def workbench_register_writers(register):
    """Register output writers (plan, program, scene).

    Call ``register(workbench.api.Writer(...))``; ``write(artifacts, context)``
    returns the file's bytes.
    """


@hookspec
def workbench_register_sensors(register):
    """Register sensor presets: ``register(workbench.api.Preset(name, make))``."""


@hookspec
def workbench_register_robots(register):
    """Register robot models: ``register(workbench.api.Preset(name, make))`` with
    ``make() -> workbench.model.Arm`` (a PUMA-type arm); the ``robot`` stage picks one by
    ``robot.preset``."""
