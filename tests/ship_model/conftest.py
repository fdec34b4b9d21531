"""Fixtures for ship_model tests: a deep box barge whose tables come from closed forms.

Box of length L, breadth B, depth D at draft T (rho = 1025):
KB = T/2, BM = B^2/(12*T), KM = KB + BM, Awp = L*B, displacement rho*L*B*T; wall-sided KN
``sin(phi)*(KB + BM*(1 + tan(phi)^2/2))``, exact while neither the deck edge immerses
(T + B/2*tan(phi) <= D) nor the bilge emerges (T - B/2*tan(phi) >= 0). With B = 10, D = 18 it
holds to 60 deg for drafts 8.67..9.33 m; the cross-curve rows stay inside that band.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from ship_model.ship import Ship, ship_from_dict

RHO = 1025.0


@dataclass(frozen=True)
class Box:
    """Closed forms of the box barge (the independent oracle)."""

    length_m: float = 100.0
    breadth_m: float = 10.0
    depth_m: float = 18.0
    draft_m: float = 9.0
    kg_m: float = 4.6
    fsm_t_m: float = 0.0
    tcg_m: float = 0.0
    rho: float = RHO

    def displacement_kg(self, draft_m: float | None = None) -> float:
        t = self.draft_m if draft_m is None else draft_m
        return self.rho * self.length_m * self.breadth_m * t

    def draft_for(self, displacement_kg: float) -> float:
        return displacement_kg / (self.rho * self.length_m * self.breadth_m)

    def kb(self, t: float | np.ndarray) -> float | np.ndarray:
        return np.asarray(t) / 2.0

    def bm(self, t: float | np.ndarray) -> float | np.ndarray:
        return self.breadth_m**2 / (12.0 * np.asarray(t))

    def kn(self, t: float | np.ndarray, phi: np.ndarray) -> np.ndarray:
        return np.sin(phi) * (self.kb(t) + self.bm(t) * (1.0 + 0.5 * np.tan(phi) ** 2))

    @property
    def kg_fluid_m(self) -> float:
        return self.kg_m + self.fsm_t_m * 1000.0 / self.displacement_kg()

    @property
    def gm_m(self) -> float:
        return float(self.kb(self.draft_m) + self.bm(self.draft_m) - self.kg_fluid_m)

    def gz(self, phi: np.ndarray | float) -> np.ndarray:
        """Wall-sided GZ = sin(phi)*(GM + BM/2*tan(phi)^2) at the condition."""
        phi = np.asarray(phi, dtype=float)
        return np.sin(phi) * (self.gm_m + 0.5 * self.bm(self.draft_m) * np.tan(phi) ** 2)

    def ld(self, phi: np.ndarray | float) -> np.ndarray:
        """Closed-form integral_0^phi GZ: GM*(1-cos) + BM/2*(1/cos + cos - 2)."""
        phi = np.asarray(phi, dtype=float)
        c = np.cos(phi)
        return self.gm_m * (1.0 - c) + 0.5 * self.bm(self.draft_m) * (1.0 / c + c - 2.0)

    def doc(
        self,
        *,
        heel_deg: np.ndarray | None = None,
        hydro_drafts_m: np.ndarray | None = None,
        cross_drafts_m: np.ndarray | None = None,
    ) -> dict[str, Any]:
        """The ship document (TOML-shaped dict, file units) of this box."""
        heel = np.arange(0.0, 61.0, 5.0) if heel_deg is None else np.asarray(heel_deg)
        th = np.linspace(1.0, 17.0, 33) if hydro_drafts_m is None else hydro_drafts_m
        tc = np.linspace(8.7, 9.3, 13) if cross_drafts_m is None else cross_drafts_m
        phi = np.deg2rad(heel)
        kn = np.array([self.kn(t, phi) for t in tc])
        kn[:, 0] = 0.0
        disp_t = lambda t: self.displacement_kg(t) / 1000.0  # noqa: E731
        return {
            "ship": {
                "name": "box barge",
                "synthetic": True,
                "description": "closed-form box barge for tests",
                "length_m": self.length_m,
                "breadth_m": self.breadth_m,
                "depth_m": self.depth_m,
                "water_density_kg_m3": self.rho,
            },
            "condition": {
                "displacement_t": disp_t(self.draft_m),
                "kg_m": self.kg_m,
                "free_surface_moment_t_m": self.fsm_t_m,
                "tcg_m": self.tcg_m,
                "lcg_m": self.length_m / 2.0,
            },
            "hydrostatics": {
                "draft_m": [float(t) for t in th],
                "displacement_t": [float(disp_t(t)) for t in th],
                "kb_m": [float(self.kb(t)) for t in th],
                "km_m": [float(self.kb(t) + self.bm(t)) for t in th],
                "waterplane_area_m2": [self.length_m * self.breadth_m] * len(th),
                "lcb_m": [self.length_m / 2.0] * len(th),
                "lcf_m": [self.length_m / 2.0] * len(th),
            },
            "cross_curves": {
                "heel_deg": [float(h) for h in heel],
                "displacement_t": [float(disp_t(t)) for t in tc],
                "kn_m": [[float(v) for v in row] for row in kn],
            },
        }


@pytest.fixture(scope="session")
def box_cls() -> type[Box]:
    """The `Box` class, to build variants (``box_cls(kg_m=5.0)``)."""
    return Box


@pytest.fixture(scope="session")
def box() -> Box:
    """The default box barge: L = 100, B = 10, D = 18, T = 9, KG = 4.6 (GM = 0.826 m)."""
    return Box()


@pytest.fixture
def box_doc(box: Box) -> dict[str, Any]:
    """A fresh (deep-copied) ship document of the default box barge."""
    return copy.deepcopy(box.doc())


@pytest.fixture(scope="session")
def box_ship(box: Box) -> Ship:
    """The default box barge as a `Ship` (immutable, shared by the session)."""
    return ship_from_dict(box.doc())
