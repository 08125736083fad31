"""Annotated images: boxes, track IDs and group hulls coloured by cohesion level."""

from __future__ import annotations

import cv2
import numpy as np

from .pipeline import Perception

__all__ = ["LEVEL_COLORS", "annotate"]

#: BGR colours of the cohesion levels (low green, medium orange, high red).
LEVEL_COLORS = {"low": (60, 200, 60), "medium": (0, 165, 255), "high": (40, 40, 230)}


def annotate(color: np.ndarray, result: Perception) -> np.ndarray:
    """A copy of ``color`` with every person's box and ID and each group's hull (image space)."""
    img = color.copy()
    for ids, coh in zip(result.grouping.groups, result.cohesion, strict=True):
        corners = np.array([[b[0], b[1]] for i in ids for b in [result.boxes[i]]] +
                           [[b[2], b[3]] for i in ids for b in [result.boxes[i]]] +
                           [[b[0], b[3]] for i in ids for b in [result.boxes[i]]] +
                           [[b[2], b[1]] for i in ids for b in [result.boxes[i]]])
        hull = cv2.convexHull(corners.astype(np.int32))
        c = LEVEL_COLORS[coh.level]
        overlay = img.copy()
        cv2.fillConvexPoly(overlay, hull, c)
        img = cv2.addWeighted(overlay, 0.25, img, 0.75, 0)
        cv2.polylines(img, [hull], True, c, 2)
        x, y = hull.reshape(-1, 2).min(axis=0)
        cv2.putText(img, f"{coh.level} {coh.C_tot:.1f}", (int(x), max(int(y) - 6, 12)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, c, 1, cv2.LINE_AA)
    for p in result.people:
        x0, y0, x1, y1 = (int(round(v)) for v in result.boxes[p.id])
        cv2.rectangle(img, (x0, y0), (x1, y1), (255, 255, 255), 1)
        cv2.putText(img, str(p.id), (x0 + 2, y0 + 14), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (255, 255, 255), 1, cv2.LINE_AA)
    return img
