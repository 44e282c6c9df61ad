"""A 48 x 48 camera with the thesis field of view: fast synthetic recordings for tests."""

from __future__ import annotations

from tofnav_cli.config import Config

SIZE = 48


def tiny_config() -> Config:
    config = Config()
    scale = SIZE / config.camera.width
    config.camera.width = config.camera.height = SIZE
    i = config.intrinsics
    i.fx, i.fy, i.cx, i.cy = i.fx * scale, i.fy * scale, i.cx * scale, i.cy * scale
    return config
