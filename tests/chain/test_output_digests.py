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
    reference_for,
    run_digests,
    synthesize_scene,
    updated,
)

STORED: dict[str, Any] = json.loads(DIGESTS.read_text())


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    directory = tmp_path_factory.mktemp("digests")
    return {scene: synthesize_scene(scene, directory) for scene in SCENES}


@pytest.fixture(scope="module")
def reference(recordings: dict[str, Path]) -> dict[str, Any]:
    """The stored set of this machine's numeric environment, known by the digests of its inputs."""
    assert (STORED["frames"], STORED["seed"]) == (FRAMES, SEED)
    inputs = {scene: message_digests(path) for scene, path in recordings.items()}
    found = reference_for(STORED, inputs)
    if found is None:
        # another float environment (or a changed synthesizer, which the machines of the stored sets catch):
        # nothing here to hold the outputs to
        pytest.skip(
            f"the synthetic recordings match none of the {len(STORED['references'])} stored reference sets: "
            "this machine's float math differs, or the synthesizer changed (tests/chain/output_digests.py)"
        )
    return found


def test_the_stored_digests_are_for_these_recordings(reference: dict[str, Any]) -> None:
    assert set(reference["inputs"]) == set(SCENES)
    assert set(reference["runs"]) == {f"{scene}-{method}" for scene in SCENES for method in METHODS}


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("scene", SCENES)
def test_outputs_are_byte_identical(
    recordings: dict[str, Path], reference: dict[str, Any], scene: str, method: str, tmp_path: Path
) -> None:
    got = run_digests(recordings[scene], method, tmp_path)
    want = reference["runs"][f"{scene}-{method}"]
    assert got["topics"].keys() == want["topics"].keys()
    for topic, digest in want["topics"].items():
        assert got["topics"][topic] == digest, f"{scene}, normals.method = {method}: {topic} differs"
    assert got["csv"] == want["csv"], f"{scene}, normals.method = {method}: the per-frame CSV differs"


def test_a_new_machine_adds_its_set_and_replace_keeps_only_it() -> None:
    first = {"inputs": {"courtyard": "a"}, "runs": {"x": 1}}
    second = {"inputs": {"courtyard": "b"}, "runs": {"x": 2}}
    both = updated(updated(None, first, replace=False), second, replace=False)
    assert both["references"] == [first, second]
    assert reference_for(both, {"courtyard": "b"}) == second and reference_for(both, {"courtyard": "c"}) is None
    again = updated(both, {"inputs": {"courtyard": "a"}, "runs": {"x": 3}}, replace=False)
    assert again["references"] == [second, {"inputs": {"courtyard": "a"}, "runs": {"x": 3}}]
    assert updated(both, first, replace=True)["references"] == [first]
