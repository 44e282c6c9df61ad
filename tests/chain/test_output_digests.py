"""The chain's outputs stay byte-identical to the reference digests (tests/chain/output_digests.py)."""

import json
from pathlib import Path
from typing import Any

import pytest

from tests.chain.output_digests import (
    DIGESTS,
    FRAMES,
    METHODS,
    SCENES,
    SEED,
    message_digests,
    run_digests,
    synthesize_scene,
)

STORED: dict[str, Any] = json.loads(DIGESTS.read_text())


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    directory = tmp_path_factory.mktemp("digests")
    return {scene: synthesize_scene(scene, directory) for scene in SCENES}


def test_the_stored_digests_are_for_these_recordings(recordings: dict[str, Path]) -> None:
    assert (STORED["frames"], STORED["seed"]) == (FRAMES, SEED)
    for scene, path in recordings.items():
        # a changed synthetic recording is not a change of the chain: regenerate from the reference tree
        assert message_digests(path) == STORED["inputs"][scene], f"the synthetic {scene} recording changed"


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("scene", SCENES)
def test_outputs_are_byte_identical(recordings: dict[str, Path], scene: str, method: str, tmp_path: Path) -> None:
    got = run_digests(recordings[scene], method, tmp_path)
    want = STORED["runs"][f"{scene}-{method}"]
    assert got["topics"].keys() == want["topics"].keys()
    for topic, digest in want["topics"].items():
        assert got["topics"][topic] == digest, f"{scene}, normals.method = {method}: {topic} differs"
    assert got["csv"] == want["csv"], f"{scene}, normals.method = {method}: the per-frame CSV differs"
