"""Test distribution: tests that share a costly module or session fixture run on one xdist worker.

Under ``--dist loadgroup`` (the Makefile's test command) each such test is put in the group of the
widest place that defines one of its shared fixtures: the module for a module fixture, the package
for a session fixture in a package's conftest. The fixture is then made once instead of once per
worker; the tests outside every group are shared out one by one as before.
"""

from __future__ import annotations

import pytest


def _shared_fixture_home(item: pytest.Item) -> str | None:
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return None
    homes = [
        definition.baseid
        for definitions in info.name2fixturedefs.values()
        for definition in definitions
        if definition.scope in ("module", "package", "session") and definition.baseid.startswith("tests")
    ]
    return min(homes, key=len) if homes else None


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        home = _shared_fixture_home(item)
        if home is not None:
            item.add_marker(pytest.mark.xdist_group(home))
