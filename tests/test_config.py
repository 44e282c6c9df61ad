import dataclasses
import tomllib

import pytest

from tofnav_cli.config import Config, dump_config, load_config
from tofnav_cli.errors import InputError


def test_dump_parses_back_to_defaults(tmp_path) -> None:
    text = dump_config(Config())
    path = tmp_path / "c.toml"
    path.write_text(text)
    assert load_config(path) == Config()
    assert tomllib.loads(text)["voxel"]["obstacle_leaf_m"] == 0.08


def test_every_parameter_has_unit_and_section() -> None:
    for group in dataclasses.fields(Config):
        for f in dataclasses.fields(group.default_factory()):  # type: ignore[misc]
            if (group.name == "frames" and f.name != "tf_chain") or f.metadata:
                assert "section" in f.metadata, f"{group.name}.{f.name}"
                assert "unit" in f.metadata


def test_precedence_file_then_flags(tmp_path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[voxel]\nobstacle_leaf_m = 0.1\n[outliers]\nneighbours = 30\n")
    config = load_config(path, {"voxel.obstacle_leaf_m": 0.05})
    assert config.voxel.obstacle_leaf_m == 0.05
    assert config.outliers.neighbours == 30
    assert config.amplitude_filter.threshold == 200.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[voxel]\nbogus = 1\n", "unknown parameter 'bogus'"),
        ("[voxel]\nobstacle_leaf_m = 'x'\n", "expected float"),
        ("[voxel\n", "not a valid TOML"),
    ],
)
def test_bad_configuration(tmp_path, text: str, message: str) -> None:
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        load_config(path)
