from typer.testing import CliRunner

from tofnav_cli.cli.app import app

runner = CliRunner()


def test_config_init_and_show(tmp_path) -> None:
    out = tmp_path / "t.toml"
    result = runner.invoke(app, ["config", "init", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "section 3.2.4" in out.read_text()
    again = runner.invoke(app, ["config", "init", "-o", str(out)])
    assert again.exit_code == 2
    shown = runner.invoke(app, ["config", "show", "--config", str(out), "--json"])
    assert shown.exit_code == 0
    assert '"obstacle_leaf_m": 0.08' in shown.stdout


def test_missing_config_is_exit_2(tmp_path) -> None:
    result = runner.invoke(app, ["config", "show", "--config", str(tmp_path / "none.toml")])
    assert result.exit_code == 2
    assert "none.toml: configuration file not found" in result.output
