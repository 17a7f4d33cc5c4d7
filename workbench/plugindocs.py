"""Generate ``docs/plugins.md``, the plugin authoring guide, from the code itself.

Hooks come from :mod:`workbench.hookspecs`, registrable objects from :mod:`workbench.api`,
artifacts from :mod:`workbench.model`, so the guide cannot drift from the API.

    python -m workbench.plugindocs > docs/plugins.md
"""

from __future__ import annotations

import inspect
import sys
from pathlib import Path

from . import api, errors, hookspecs, model, params

INTRO = """\
# Writing a workbench plugin

A plugin is an ordinary Python distribution with an entry point in the `workbench` group.
The workbench loads it at start-up, calls its hooks, and from then on its readers, stages and
writers are used exactly like the built-in ones (which are plugins too, registered through
the same hooks). Start from `plugins/workbench-plugin-template`: one module of about
{template_lines} lines and a `pyproject.toml`.

```toml
[project.entry-points.workbench]
myplugin = "myplugin"          # the module holding the hook implementations
```

```python
import workbench
from workbench.api import Stage
from workbench.params import Param

WORKBENCH_API = {api_version}   # refused at load when the workbench has another API version

@workbench.hookimpl
def workbench_register_stages(register):
    register(Stage(kind="select", name="my_select", run=run, requires=("viewpoints",),
                   params=(Param("limit", "int", 10, min=1, help="Keep at most this many."),)))
```

`workbench plugins` lists every plugin, its version and what it registered.

## Loading, isolation and precedence

- Built-ins load first, then entry points in name order, then nothing else.
- `WORKBENCH_PLUGINS=a,b` loads only the named entry points (`none`: no third-party plugin).
- `WORKBENCH_TRACE_HOOKS=1` prints which plugin answered each hook and what it registered.
- A plugin that raises at import or inside a hook is reported by name (`workbench plugins`,
  the app's log, a warning line of `workbench plan`); everything else keeps working.
- A hook whose name is not one below (a typo) gets the plugin refused with that name.
- A plugin declaring another `WORKBENCH_API` than {api_version} is refused with a message saying so.
- Two registrations of the same stage (same kind and name), reader, writer or preset: the
  **first one wins** and the second plugin is named in a problem line. Built-ins register
  first, so a plugin cannot silently replace a built-in; give yours its own name and select it
  with `--use KIND=NAME`.
- A stage that raises, or returns the wrong artifact type or a malformed one (checked by the
  artifact's `validate()` at the stage boundary), fails with a message naming the stage and
  its plugin; user errors (`workbench.errors.InputError` and subclasses) pass through as they
  are, with exit code 2.

## Testing a plugin

- Unit-test your functions directly: a stage's `run(inputs, params, progress)` takes
  artifacts you can build by hand (`workbench.model`) and `workbench.api.Progress()`.
- Drive the whole pipeline with `workbench.pipeline.Pipeline(workbench.plugins.load_registry())`,
  or pass your plugin object without installing it: `load_registry(extra=[("name", module)])`.
- Discovery: install the package (`pip install .`) and check `workbench plugins` lists it.
- Replays: a `--script` file (see `docs/scripts.md`) with `use` and `set` actions for your
  stage runs headless; `workbench --script session.toml` writes the plan.
The template's `tests/test_template.py` does all four.
"""


def _doc(obj) -> str:
    return inspect.cleandoc(obj.__doc__ or "").strip()


def _section(title: str, body: str) -> str:
    return f"## {title}\n\n{body.strip()}\n"


def generate() -> str:
    template = Path(__file__).resolve().parents[1] / "plugins" / "workbench-plugin-template" / "src" / \
        "workbench_plugin_template" / "__init__.py"
    lines = len(template.read_text().splitlines()) if template.is_file() else 0
    out = [INTRO.format(template_lines=lines, api_version=hookspecs.API_VERSION)]

    hooks = []
    for name, fn in inspect.getmembers(hookspecs, inspect.isfunction):
        if name.startswith("workbench_"):
            sig = inspect.signature(fn)
            hooks.append(f"### `{name}{sig}`\n\n{_doc(fn)}\n")
    out.append(_section("Hooks", "\n".join(hooks)))

    objs = []
    for cls in (api.Stage, api.Reader, api.Writer, api.Preset, api.Progress):
        objs.append(f"### `workbench.api.{cls.__name__}`\n\n```\n{_doc(cls)}\n```\n")
    out.append(_section("What you register", "\n".join(objs)))

    rows = ["| kind | provides | default implementation |", "| --- | --- | --- |"]
    rows += [f"| `{k}` | `{api.PROVIDES[k]}` | `{api.DEFAULTS.get(k, '')}` |" for k in api.KINDS]
    kinds = ("Stages run in this order; a stage names the artifacts it reads in `requires` "
             "(any earlier artifact, plus the context artifacts `part`, `readers`, `sensors` and `robots`) "
             "and returns the artifact of its kind.\n\n" + "\n".join(rows))
    out.append(_section("Stage kinds", kinds))

    arts = []
    for name, cls in model.ARTIFACT_TYPES.items():
        arts.append(f"### `{name}`: `{cls.__module__}.{cls.__name__}`\n\n```\n{_doc(cls)}\n```\n")
    out.append(_section("Artifacts", "\n".join(arts)))

    out.append(_section("Parameters", (
        "Declare parameters as `workbench.params.Param`; they are validated the same way in the "
        "CLI (`--set KIND.PARAM=VALUE`), in the app's parameter panel (with unit and range shown) "
        "and in scripts, and every value used is recorded in `plan.json` under `parameters`.\n\n"
        f"```\n{_doc(params.Param)}\n```")))

    errs = [f"- `{c.__name__}`: {_doc(c).splitlines()[0]}" for c in
            (errors.InputError, errors.ReaderError, errors.ParameterError, errors.PluginError,
             errors.PlanningError, errors.Cancelled)]
    out.append(_section("Errors", "\n".join(errs)))
    return "\n".join(out)


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(generate())
