"""Every CLI option's default is its library config's default (docs/architecture.md: a config dataclass is the only
home of its defaults).

The check walks every command of the typer app, so a new command or option is checked too: an option named like
a shared run parameter (:data:`SHARED`) must belong to a command bound to a config that has it, and every option of
a bound command whose name is a field of one of its configs (or of a config nested in it: ``TrainConfig.policy``)
must default to that field's default.
"""

from __future__ import annotations

import dataclasses

from cli_helpers import all_commands

SHARED = {"steps_per_query", "image_size", "cameras", "apple_jitter", "max_steps", "window", "t0", "lam",
          "query_timeout", "chunk", "temporal_ensemble", "activation", "steps"}
"""Option names that mean the same run parameter wherever they appear."""
ALIASES = {"query_timeout": "query_timeout_s", "window": "DEFAULT_WINDOW"}
"""Option name → config attribute where the two are spelled differently."""
LIBRARY_DECIDES = {("sensitivity", "cameras"), ("sensitivity", "image_size"), ("train", "precision")}
"""Options whose default ``None`` hands the choice to the library (the policy's own cameras and image size, the
CPU's training precision)."""


def _configs() -> dict[tuple[str, ...], tuple[type, ...]]:
    from handprior.evaluation.collect import CollectConfig
    from handprior.evaluation.rollout import RolloutSettings
    from handprior.metrics.cells import MetricParams
    from handprior.sensitivity.openloop import SensitivitySettings
    from handprior.sim.scene import SceneConfig
    from handprior.training.train_config import TrainConfig

    return {
        ("eval",): (RolloutSettings,),
        ("sweep",): (RolloutSettings, MetricParams),
        ("collect",): (CollectConfig,),
        ("collect-groups",): (CollectConfig,),
        ("train",): (TrainConfig,),
        ("metrics",): (MetricParams,),
        ("report",): (MetricParams,),
        ("poses", "risk"): (MetricParams,),
        ("sensitivity",): (SensitivitySettings,),
        ("sim", "check"): (SceneConfig,),
    }


def _field_default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    return None if f.default_factory is dataclasses.MISSING else f.default_factory()


def _default(config: type, name: str):
    """The config's default for ``name`` (a field, a field of a config its default nests, or a class attribute),
    or ``None`` when it has none."""
    nested = []
    for f in dataclasses.fields(config):
        value = _field_default(f)
        if f.name == ALIASES.get(name, name):
            return value
        if dataclasses.is_dataclass(value):
            nested.append(value)
    for value in nested:
        if name in {f.name for f in dataclasses.fields(value)}:
            return getattr(value, name)
    return getattr(config, ALIASES[name], None) if name in ALIASES else None


def _parsed(path: tuple[str, ...], name: str, option_default):
    """An option default spelled as a word the command parses (``--joints arms``), parsed as the command does."""
    if (path, name) == (("sensitivity",), "joints"):
        from handprior.sensitivity.openloop import parse_joint_set

        return parse_joint_set(option_default)
    if (path, name) == (("eval",), "image_size"):
        from handprior.cli.eval import _image_size

        return _image_size(option_default)
    return option_default


def _as_option(value, option_default):
    """A config value in the option's form: tuples as comma-separated strings, square sizes as one side, a seed
    range as its length."""
    if isinstance(value, tuple) and isinstance(option_default, str):
        return ",".join(map(str, value))
    if isinstance(value, tuple) and isinstance(option_default, int) and not isinstance(option_default, bool):
        return value[0] if len(set(value)) == 1 and len(value) == 2 else len(value)
    return value


def test_every_cli_default_is_its_library_configs_default():
    bound = _configs()
    compared, wrong, unbound = 0, [], []
    for path, command in all_commands():
        configs = bound.get(path, ())
        for param in command.params:
            if param.name == "seed":  # a seed is each command's own (collect's, eval's, the bootstrap's)
                continue
            if param.default is None and (path[0], param.name) in LIBRARY_DECIDES:
                continue
            defaults = [(c, _default(c, param.name)) for c in configs if _default(c, param.name) is not None]
            if not defaults:
                if param.name in SHARED:
                    unbound.append(f"{' '.join(path)} --{param.name}")
                continue
            for config, value in defaults:
                compared += 1
                option_default = _parsed(path, param.name, param.default)
                if _as_option(value, option_default) != option_default:
                    wrong.append(f"{' '.join(path)} --{param.name} = {param.default!r}, "
                                 f"{config.__name__} says {value!r}")
    assert not unbound, f"options of run parameters on commands bound to no config: {unbound}"
    assert not wrong, "\n".join(wrong)
    assert compared >= 40  # the walk reached the commands

