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
