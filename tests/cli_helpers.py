"""Running ``handprior`` sub-commands in-process from tests."""

from typer.testing import CliRunner

from handprior.cli import _common, _register, app

_register()
RUNNER = CliRunner()


def run_poses(monkeypatch, *args):
    """``handprior poses ARGS`` in-process, with console lines wide enough that messages are not wrapped."""
    from handprior.cli import poses as poses_cli

    monkeypatch.setattr(_common.err, "width", 10_000)
    monkeypatch.setattr(poses_cli.out, "width", 10_000)
    return RUNNER.invoke(app, ["poses", *map(str, args)])


def report_h_priors(run_dirs, tmp_path) -> dict[tuple[str, str], float]:
    """H_prior per (policy, pose) of the baseline cells of ``handprior report RUN_DIRS`` (its report.json), with
    the report's default window."""
    import json

    out = tmp_path / "report" / "report.html"
    result = RUNNER.invoke(app, ["report", *map(str, run_dirs), "--out", str(out)])
    assert result.exit_code == 0, result.output
    cells = json.loads(out.with_suffix(".json").read_text())["metrics"]["cells"]
    return {(c["policy"], c["pose"]): c["h_prior"] for c in cells if c["condition"] == "none"}


def all_commands() -> list[tuple[tuple[str, ...], object]]:
    """Every leaf command of the typer app with its path (``("poses", "risk")``), as click commands."""
    import typer

    def walk(command, path=()):
        if hasattr(command, "commands"):
            for name, sub in command.commands.items():
                yield from walk(sub, (*path, name))
        else:
            yield path, command

    return list(walk(typer.main.get_command(app)))
