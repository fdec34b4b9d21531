"""The real-time side imports light: no CasADi, trimesh or matplotlib behind the controller's
interface or the gateway's server; ``ship_model`` loads its heavy modules on first use."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("casadi", "trimesh", "matplotlib")


def _loaded_after(statement: str) -> list[str]:
    """Run ``statement`` in a fresh interpreter; the heavy modules it left in ``sys.modules``."""
    code = f"import sys\n{statement}\nprint(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True
    ).stdout
    return out.split()


@pytest.mark.parametrize("module", ["controller.interface", "gateway.server", "ship_model"])
def test_light_import(module: str) -> None:
    if module.startswith("gateway"):
        pytest.importorskip("asyncua")
    assert _loaded_after(f"import {module}") == []


def test_ship_model_loads_a_name_on_first_use() -> None:
    assert _loaded_after("import ship_model as sm\nsm.RollModel") == ["casadi"]
    assert "trimesh" in _loaded_after("import ship_model as sm\nsm.Hull")


def test_ship_model_exports_every_public_name() -> None:
    import ship_model

    assert set(ship_model.__all__) <= set(dir(ship_model))
    for name in ship_model.__all__:
        assert getattr(ship_model, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        ship_model.nope  # noqa: B018
