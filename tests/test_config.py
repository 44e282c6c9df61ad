import dataclasses
import tomllib

import pytest

from tofnav_cli.config import Config, Range, check_config, dump_config, load_config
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


def test_every_numeric_parameter_declares_a_range_its_default_is_in() -> None:
    config = Config()
    check_config(config, "defaults:")
    for group in dataclasses.fields(config):
        section = getattr(config, group.name)
        for f in dataclasses.fields(section):
            value = getattr(section, f.name)
            numeric = isinstance(value, int | float) and not isinstance(value, bool)
            numbers = isinstance(value, list) and all(isinstance(v, int | float | list) for v in value)
            if numeric or (numbers and f.name != "tf_chain"):
                assert isinstance(f.metadata.get("range"), Range), f"{group.name}.{f.name}"


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        ("[costmap]\nresolution_m = 0\n", ["[costmap] resolution_m = 0.0", "from 0.001 to 10"]),
        ("[costmap]\nresolution_m = -0.05\n", ["resolution_m = -0.05"]),
        ("[costmap]\nresolution_m = 1e-9\n", ["resolution_m = 1e-09"]),
        ("[costmap]\nresolution_m = 0.002\n", ["5000 x 5000 x 10 voxels", "at most"]),
        ("[costmap]\npublish_every_frames = -1\n", ["publish_every_frames = -1", "whole number >= 1"]),
        ("[voxel]\nobstacle_leaf_m = 0\n", ["[voxel] obstacle_leaf_m = 0.0"]),
        ("[outliers]\nneighbours = 0\n", ["[outliers] neighbours = 0", "from 1 to 1000"]),
        ("[outliers]\nneighbours = 2.5\n", ["neighbours = 2.5", "whole number"]),
        ("[normals]\nmax_half_window_px = 100000\n", ["max_half_window_px = 100000", "from 1 to 32"]),
        ("[amplitude_filter]\nthreshold = nan\n", ["threshold = nan", "finite number >= 0"]),
        ("[jump_edge]\nmin_jump_m = inf\n", ["min_jump_m = inf"]),
        ("[pass_through]\nmin_m = 6.0\n", ["min_m 6.0 must be below max_m 5.0"]),
        ("[costmap]\nwidth_m = 1" + "0" * 400 + "\n", ["width_m = ", "expected a finite number"]),
        ("[traversability]\nnormal_limit_camera = [1.0, 0.2]\n", ["expected 3 entries"]),
        ("[robot]\nfootprint = [[0, 0], [1, 0], [1]]\n", ["footprint: a point is [1]"]),
        ("[target_free]\ngates_m = [0.1, 0.0]\n", ["gates_m[1] = 0.0", "> 0"]),
        ('[[frames.tf_chain]]\nparent = "a"\nchild = "b"\nfoo = 1\n', ["tf_chain[0]: unknown key 'foo'"]),
        ("[frames]\ntf_chain = [1]\n", ["tf_chain[0]: expected a table", "got 1"]),
        ("[frames]\ntf_chain = 3\n", ["tf_chain: expected a list of tables"]),
        ('[[frames.tf_chain]]\nparent = "a"\nchild = "b"\nrpy = [0, nan, 0]\n', ["rpy = [0, nan, 0]"]),
        ('[[frames.tf_chain]]\nparent = "a"\n', ["expected a parent and a child"]),
    ],
)
def test_values_out_of_range_are_refused_in_one_line(tmp_path, text: str, needles: list[str]) -> None:
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(InputError) as error:
        load_config(path)
    message = str(error.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    for needle in needles:
        assert needle in message


def test_flag_overrides_are_checked_too() -> None:
    with pytest.raises(InputError, match=r"option: \[global_planner\] bspline_dt_s = 0.0"):
        load_config(None, {"global_planner.bspline_dt_s": 0.0})


def test_a_directory_as_configuration(tmp_path) -> None:
    with pytest.raises(InputError, match="is a directory"):
        load_config(tmp_path)


def test_dump_escapes_names_that_do_not_print(tmp_path) -> None:
    config = Config()
    config.camera.frame_id = 'cam"\\\n\x1b[31m\u202e\x7f😀'
    text = dump_config(config)
    assert "\x1b" not in text and "\u202e" not in text and 'cam\\"' in text
    path = tmp_path / "c.toml"
    path.write_text(text)
    assert load_config(path).camera.frame_id == config.camera.frame_id
