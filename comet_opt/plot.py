"""Pictures of a planned scene (needs the ``[plot]`` extra: matplotlib)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from comet_opt.core.files import atomic_write
from comet_opt.method.scene import ScenePlan

__all__ = ["LEVEL_COLOURS", "plot_scene", "draw_scene"]

#: Group colours by cohesion level (individuals grey).
LEVEL_COLOURS = {"low": "tab:green", "medium": "tab:orange", "high": "tab:red", None: "0.5"}


def draw_scene(ax, scene: ScenePlan) -> None:
    """Draw people, groups by cohesion level, PFZs, the reachable circle and both directions."""
    from matplotlib.patches import Polygon as MplPolygon

    robot = scene.robot
    fz = scene.frozone.zone
    if fz is not None and fz.has_interior:
        ax.add_patch(MplPolygon(fz.vertices, closed=True, fill=False, ls="--", lw=1.5,
                                ec="tab:blue", label="Frozone PFZ"))
    for rep in scene.reports:
        level = rep.cohesion.level if rep.cohesion is not None else None
        col = LEVEL_COLOURS[level]
        P = rep.group.positions
        V = rep.group.velocities
        ax.scatter(P[:, 0], P[:, 1], s=40, color=col, zorder=3)
        ax.quiver(P[:, 0], P[:, 1], V[:, 0], V[:, 1], color=col, angles="xy",
                  scale_units="xy", scale=1.0, width=0.004, zorder=3)
        for person in rep.group.members:
            ax.annotate(str(person.id), person.position, textcoords="offset points",
                        xytext=(4, 4), fontsize=7)
        if rep.zone_index is not None:
            z = scene.zones[rep.zone_index]
            lab = f"C={rep.cohesion.C_tot:.2f} ({level})" if rep.cohesion else "individual"
            ax.add_patch(MplPolygon(z.vertices, closed=True, alpha=0.25, color=col, label=lab))
    c = robot.position
    r = scene.problem.radius
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(c[0] + r * np.cos(t), c[1] + r * np.sin(t), color="0.3", lw=0.8,
            label="reachable targets p(phi)")
    ax.scatter(*c, marker="s", s=80, color="k", zorder=4, label="robot")
    ax.scatter(*robot.goal, marker="*", s=150, color="gold", ec="k", zorder=4, label="goal")
    for name, phi, col in (("CoMet", scene.comet.phi, "tab:green"),
                           ("Frozone", scene.frozone.phi, "tab:blue")):
        if phi is None:
            continue
        p = scene.problem.point(phi)
        ax.annotate("", p, c, arrowprops={"arrowstyle": "->", "color": col, "lw": 2})
        ax.plot([], [], color=col, lw=2, label=f"{name}: phi={np.degrees(phi):.1f} deg")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(f"CoMet {scene.comet.mode}, Frozone {scene.frozone.mode}")


def plot_scene(scene: ScenePlan, path: str | os.PathLike) -> Path:
    """Draw ``scene`` into the image ``path`` (written atomically); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, ax = plt.subplots(figsize=(8, 6))
    try:
        draw_scene(ax, scene)
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, bbox_inches="tight"))
    finally:
        plt.close(fig)
    return path
