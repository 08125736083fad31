"""Readers for the ETH/UCY pedestrian format: ``obsmat.txt`` and ``groups.txt``.

The format and its quirks are described in ``../shared/data/README.md`` (and in
``docs/groups-eval.md``):

* ``obsmat.txt`` has 8 whitespace-separated columns
  ``frame pedestrian_ID pos_x pos_z pos_y v_x v_z v_y`` (metres, m/s on the ground plane);
  ``pos_z``/``v_z`` are zero, so columns 0, 1, 2, 4, 5 and 7 are used. It may be plain text or
  gzip-compressed (detected from the magic bytes, not the file name).
* One sample every 0.4 s. The video frame step between samples differs between sequences (6 on
  ETH, 10 on Hotel and zara) and the ETH frame grid changes phase after gaps, so frames are never
  snapped to a global ``frame % step`` grid: every distinct frame number is one sample, and its
  time is ``frame / step * dt`` with ``step`` the most common difference between consecutive
  annotated frames.
* ``groups.txt`` holds one group per line; lines with fewer than two distinct IDs (blank lines, a
  line holding only a space, students03's leading count line) are not groups. Repeated IDs on a
  line count once, and overlapping lines are merged into connected components, as Yamaguchi et
  al.'s loader does (ETH: 61 lines -> 58 groups).
"""

from __future__ import annotations

import gzip
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from comet_opt.core.types import Person

__all__ = [
    "DatasetError",
    "Trajectories",
    "read_obsmat",
    "read_groups",
    "merge_groups",
    "SAMPLE_INTERVAL",
]

#: Time between two obsmat samples (s), from the EWAP/UCY ``info.txt`` notes.
SAMPLE_INTERVAL = 0.4


class DatasetError(ValueError):
    """A data file is missing, unreadable or malformed; the message names the file and line."""


def _read_text(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError) as exc:
            raise DatasetError(f"{path}: corrupt gzip data ({exc})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise DatasetError(f"{path}: not a text file") from None


@dataclass(frozen=True)
class Trajectories:
    """All samples of one sequence, sorted by frame then pedestrian ID.

    Attributes
    ----------
    frame, pid : ndarray of int, shape (N,)
        Video frame number and pedestrian ID of each sample.
    position, velocity : ndarray, shape (N, 2)
        Ground-plane position (m) and velocity (m/s), world frame ``(x, y)``.
    frames : ndarray of int, shape (F,)
        The distinct annotated frames, ascending.
    times : ndarray, shape (F,)
        Time of each annotated frame (s): ``frame / frame_step * dt``.
    frame_step : int
        The most common difference between consecutive annotated frames.
    source : str
        Where the data came from (for messages).
    """

    frame: np.ndarray
    pid: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    frame_step: int
    dt: float = SAMPLE_INTERVAL
    source: str = ""
    frames: np.ndarray = field(init=False)
    times: np.ndarray = field(init=False)
    _bounds: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        frames, start = np.unique(self.frame, return_index=True)
        bounds = np.append(start, self.frame.size)
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "times", frames / float(self.frame_step) * self.dt)
        object.__setattr__(self, "_bounds", bounds)

    @property
    def ids(self) -> np.ndarray:
        """Distinct pedestrian IDs, ascending."""
        return np.unique(self.pid)

    def __len__(self) -> int:
        return int(self.frames.size)

    def people(self, k: int) -> list[Person]:
        """The people of the ``k``-th annotated frame as :class:`~comet_opt.core.types.Person`."""
        a, b = int(self._bounds[k]), int(self._bounds[k + 1])
        return [Person(int(self.pid[r]), self.position[r], self.velocity[r]) for r in range(a, b)]

    def ids_at(self, k: int) -> np.ndarray:
        return self.pid[int(self._bounds[k]):int(self._bounds[k + 1])]

    def iter_frames(self) -> Iterator[tuple[int, float, list[Person]]]:
        """Yield ``(frame, time, people)`` for every annotated frame in order."""
        for k in range(len(self)):
            yield int(self.frames[k]), float(self.times[k]), self.people(k)


def read_obsmat(path: str | Path, dt: float = SAMPLE_INTERVAL) -> Trajectories:
    """Read an ETH/UCY ``obsmat.txt`` (plain or gzip).

    Parameters
    ----------
    path : str or Path
        The file.
    dt : float
        Time between consecutive samples of one person (s); 0.4 s in ETH/UCY.

    Raises
    ------
    DatasetError
        Naming the file and line when a row does not have 8 finite numbers, a frame or ID is not an
        integer, a (frame, ID) pair repeats, or the file has no rows.
    """
    path = Path(path)
    if not (np.isfinite(dt) and dt > 0):
        raise DatasetError(f"dt: must be a positive number, got {dt!r}")
    rows: list[list[float]] = []
    for lineno, line in enumerate(_read_text(path).splitlines(), start=1):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) != 8:
            raise DatasetError(
                f"{path}:{lineno}: expected 8 columns "
                f"(frame id pos_x pos_z pos_y v_x v_z v_y), got {len(tokens)}")
        try:
            values = [float(t) for t in tokens]
        except ValueError:
            raise DatasetError(f"{path}:{lineno}: non-numeric value in {line.strip()!r}") from None
        if not all(np.isfinite(values)):
            raise DatasetError(f"{path}:{lineno}: non-finite value in {line.strip()!r}")
        if values[0] != round(values[0]) or values[1] != round(values[1]):
            raise DatasetError(f"{path}:{lineno}: frame and pedestrian ID must be integers")
        rows.append(values)
    if not rows:
        raise DatasetError(f"{path}: no observations (empty obsmat)")
    table = np.asarray(rows, dtype=float)
    frame = table[:, 0].astype(np.int64)
    pid = table[:, 1].astype(np.int64)
    order = np.lexsort((pid, frame))
    frame, pid, table = frame[order], pid[order], table[order]
    same = (np.diff(frame) == 0) & (np.diff(pid) == 0)
    if np.any(same):
        k = int(np.flatnonzero(same)[0])
        raise DatasetError(
            f"{path}: pedestrian {pid[k]} appears twice in frame {frame[k]}")
    frames = np.unique(frame)
    if frames.size > 1:
        steps, counts = np.unique(np.diff(frames), return_counts=True)
        frame_step = int(steps[np.argmax(counts)])
    else:
        frame_step = 1
    return Trajectories(
        frame=frame,
        pid=pid,
        position=np.ascontiguousarray(table[:, [2, 4]]),
        velocity=np.ascontiguousarray(table[:, [5, 7]]),
        frame_step=frame_step,
        dt=float(dt),
        source=str(path),
    )


def merge_groups(lines: Sequence[Sequence[int]]) -> list[tuple[int, ...]]:
    """Merge overlapping ID sets into connected components; drop sets of fewer than 2 IDs.

    Returns the groups as sorted tuples, ordered by their smallest ID.

    >>> merge_groups([[240, 239, 238, 237], [241, 242, 238, 238], [242, 241], [5], [1, 2]])
    [(1, 2), (237, 238, 239, 240, 241, 242)]
    """
    parent: dict[int, int] = {}

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for line in lines:
        ids = sorted(set(int(i) for i in line))
        if len(ids) < 2:
            continue
        for i in ids:
            parent.setdefault(i, i)
        root = find(ids[0])
        for i in ids[1:]:
            r = find(i)
            if r != root:
                parent[max(r, root)] = min(r, root)
                root = min(r, root)
    components: dict[int, list[int]] = {}
    for i in parent:
        components.setdefault(find(i), []).append(i)
    return sorted((tuple(sorted(c)) for c in components.values()), key=lambda g: g[0])


def read_groups(path: str | Path) -> list[tuple[int, ...]]:
    """Read a ``groups.txt`` (plain or gzip): one group of pedestrian IDs per line.

    Lines with fewer than two distinct IDs are not groups; overlapping lines are merged
    (see :func:`merge_groups`).

    Raises
    ------
    DatasetError
        Naming the file and line when a token is not an integer ID.
    """
    path = Path(path)
    lines: list[list[int]] = []
    for lineno, line in enumerate(_read_text(path).splitlines(), start=1):
        ids = []
        for token in line.split():
            try:
                value = float(token)
            except ValueError:
                raise DatasetError(
                    f"{path}:{lineno}: expected pedestrian IDs, got {token!r}") from None
            if not np.isfinite(value) or value != round(value):
                raise DatasetError(f"{path}:{lineno}: pedestrian ID must be an integer, "
                                   f"got {token!r}")
            ids.append(int(value))
        lines.append(ids)
    return merge_groups(lines)
