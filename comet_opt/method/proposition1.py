"""Proposition 1 of the paper (``phi_com <= phi_froz``) checked on one scene (SPEC §6).

The premise (every group PFZ lies inside the Frozone PFZ) can fail, since CoMet predicts with a
group's mean velocity and selects whole groups (SPEC §5); the check reports the premise and both
comparisons, so counterexamples are shown rather than hidden.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .scene import ScenePlan

__all__ = ["Prop1Check", "check_proposition1"]


@dataclass
class Prop1Check:
    """Proposition 1 on one scene (SPEC §6): each item true/false, or None if not applicable."""

    premise: bool
    comet_le_phi1: bool | None
    comet_le_froz: bool | None
    phi_com: float | None
    phi_1: float | None
    phi_froz: float | None

    @property
    def counterexample(self) -> bool:
        """True when the premise holds and a comparison the proof implies fails."""
        return self.premise and self.comet_le_phi1 is False

    def to_json(self) -> dict[str, Any]:
        return {"premise": self.premise, "comet_le_phi1": self.comet_le_phi1,
                "comet_le_froz": self.comet_le_froz, "phi_com": self.phi_com,
                "phi_1": self.phi_1, "phi_froz": self.phi_froz,
                "counterexample": self.counterexample}


def check_proposition1(scene: ScenePlan, tol: float = 1e-9) -> Prop1Check:
    """Check the premise (every group PFZ inside the Frozone PFZ) and both comparisons.

    Only the zones of people (``group`` and ``individual``) enter the premise; walls and cone
    limits, when the scene has them, are shared by both problems.
    """
    fz = scene.frozone.zone
    people_zones = scene.person_zones
    if fz is None or not fz.has_interior:
        premise = len(people_zones) == 0
    else:
        grown = fz.shape.buffer(1e-9 * max(1.0, scene.problem.scale), join_style="mitre")
        premise = all(grown.contains(z.shape) for z in people_zones)
    com = scene.comet
    phi_com = com.phi
    phi_1 = scene.frozone.phi_1
    le1 = None
    if com.mode == "avoid" and phi_1 is not None:
        le1 = abs(phi_com) <= abs(phi_1) + tol
    lef = None
    if com.found and scene.frozone.phi is not None:
        lef = abs(phi_com) <= abs(scene.frozone.phi) + tol
    return Prop1Check(premise, le1, lef, phi_com, phi_1, scene.frozone.phi)
