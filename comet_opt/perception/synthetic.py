"""A synthetic RGB-D camera: people as cylinders with spherical heads on a ground plane.

Used by the tests and the benchmark (known ground truth). Each person moves at constant
velocity in the world; the robot (and camera) may move too (``robot_velocity``, world frame),
so a test can check that the robot's motion does not leak into walking vectors. The depth image
is ray-cast exactly, then degraded like a stereo depth camera:

* noise growing with the square of depth, ``sigma = sigma0 + k * Z^2`` (``depth_noise``);
* holes: random dropped pixels, random hole blobs, an "occlusion shadow" band at depth edges,
  and no return beyond ``max_range`` (all marked 0).

Ground truth per frame (:class:`PersonTruth`): world and robot-frame positions, velocity, the
projected box, the visible fraction (occlusion), and the face (nose tip and direction, world and
camera frames, and the six :data:`~comet_opt.perception.faces.FACE_MODEL` landmarks in pixels).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from .detection import Detection
from .faces import FACE_MODEL, FacePose, head_pose
from .frames import CameraMount, Intrinsics, Odometry, RGBDFrame

__all__ = ["SyntheticPerson", "DepthNoise", "SyntheticScene", "PersonTruth", "FrameTruth",
           "OracleFaces", "SyntheticSource"]


@dataclass(frozen=True)
class SyntheticPerson:
    """A walker: world ``position`` at t = 0, ``velocity``, face heading (world, rad).

    ``face_yaw=None`` faces the walking direction (or +x when static).
    """

    id: int
    position: tuple[float, float]
    velocity: tuple[float, float] = (0.0, 0.0)
    face_yaw: float | None = None
    radius: float = 0.2
    height: float = 1.7
    head_radius: float = 0.11
    color: tuple[int, int, int] | None = None

    def at(self, t: float) -> np.ndarray:
        return np.asarray(self.position, float) + np.asarray(self.velocity, float) * t

    @property
    def yaw(self) -> float:
        if self.face_yaw is not None:
            return float(self.face_yaw)
        vx, vy = self.velocity
        return math.atan2(vy, vx) if math.hypot(vx, vy) > 1e-9 else 0.0


@dataclass(frozen=True)
class DepthNoise:
    """Depth degradation: ``sigma0 + k Z^2`` noise (m), hole fractions, edge band, range."""

    sigma0: float = 0.002
    k: float = 0.002
    dropout: float = 0.02
    hole_blobs: int = 4
    edge_band: int = 2
    max_range: float = 8.0

    @classmethod
    def none(cls) -> DepthNoise:
        return cls(0.0, 0.0, 0.0, 0, 0, 1e9)


@dataclass(frozen=True)
class PersonTruth:
    id: int
    position: np.ndarray
    velocity: np.ndarray
    robot_position: np.ndarray
    box: np.ndarray
    visible: float
    face_world: tuple[np.ndarray, np.ndarray]
    face_camera: FacePose | None
    landmarks: np.ndarray | None


@dataclass(frozen=True)
class FrameTruth:
    t: float
    odometry: Odometry
    people: list[PersonTruth]

    def detections(self, min_visible: float = 0.3, jitter: float = 0.0,
                   rng: np.random.Generator | None = None) -> list[Detection]:
        """Oracle detections of people at least ``min_visible`` visible (box jitter, pixels)."""
        out = []
        for p in self.people:
            if p.visible < min_visible:
                continue
            box = p.box.copy()
            if jitter > 0:
                box = box + (rng or np.random.default_rng()).normal(0, jitter, 4)
            out.append(Detection(box, 1.0))
        return out


def _rgb(pid: int) -> tuple[int, int, int]:
    hue = (pid * 47) % 180
    c = cv2.cvtColor(np.uint8([[[hue, 200, 200]]]), cv2.COLOR_HSV2BGR)[0, 0]
    return int(c[0]), int(c[1]), int(c[2])


@dataclass
class SyntheticScene:
    """People, camera and robot motion; ``render(t) -> (RGBDFrame, FrameTruth)``."""

    people: Sequence[SyntheticPerson]
    intrinsics: Intrinsics = field(
        default_factory=lambda: Intrinsics.from_fov(640, 480, math.radians(69.0)))
    mount: CameraMount = field(default_factory=lambda: CameraMount(height=1.0))
    robot_position: tuple[float, float] = (0.0, 0.0)
    robot_yaw: float = 0.0
    robot_velocity: tuple[float, float] = (0.0, 0.0)
    noise: DepthNoise = field(default_factory=DepthNoise)
    seed: int = 0

    def __post_init__(self) -> None:
        ids = [p.id for p in self.people]
        if len(set(ids)) != len(ids):
            raise ValueError("synthetic.people: ids must be unique")
        self._rng = np.random.default_rng(self.seed)
        K = self.intrinsics
        self._a = (np.arange(K.width) - K.cx) / K.fx          # X / Z per column
        self._b = (np.arange(K.height) - K.cy) / K.fy         # Y / Z per row

    def odometry(self, t: float) -> Odometry:
        p = np.asarray(self.robot_position, float) + np.asarray(self.robot_velocity, float) * t
        return Odometry(p[0], p[1], self.robot_yaw)

    def _to_robot(self, odo: Odometry, world: np.ndarray) -> np.ndarray:
        c, s = math.cos(odo.yaw), math.sin(odo.yaw)
        d = np.asarray(world, float) - [odo.x, odo.y]
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])

    def _optical(self, robot_xyz: np.ndarray) -> np.ndarray:
        m = self.mount
        x, y, z = robot_xyz
        return np.array([-(y - m.y), -(z - m.height), x - m.x])

    def _project(self, P: np.ndarray) -> np.ndarray:
        K = self.intrinsics
        P = np.asarray(P, float).reshape(-1, 3)
        return np.stack([K.fx * P[:, 0] / P[:, 2] + K.cx, K.fy * P[:, 1] / P[:, 2] + K.cy], 1)

    def render(self, t: float) -> tuple[RGBDFrame, FrameTruth]:
        K, m = self.intrinsics, self.mount
        H, W = K.height, K.width
        odo = self.odometry(t)
        a, b = self._a[None, :], self._b[:, None]
        # ground plane: robot-frame z = m.height - Z b = 0
        with np.errstate(divide="ignore"):
            depth = np.where(b > 1e-6, m.height / np.where(b > 1e-6, b, 1.0), np.inf)
        depth = np.broadcast_to(depth, (H, W)).astype(np.float64).copy()
        owner = np.full((H, W), -1, np.int32)
        shade = np.zeros((H, W), np.float32)
        head_px = np.zeros((H, W), bool)
        infos = []
        for k, person in enumerate(self.people):
            rp = self._to_robot(odo, person.at(t))
            px, py = rp[0] - m.x, rp[1] - m.y            # relative to the optical centre
            if px <= person.radius + 0.05:
                infos.append((rp, None))
                continue
            corners = []
            for dx in (-person.radius, person.radius):
                for dy in (-person.radius, person.radius):
                    for z in (0.0, person.height):
                        corners.append(self._optical(np.array([rp[0] + dx, rp[1] + dy, z])))
            uv = self._project(np.array(corners))
            box = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
            u0, v0 = max(int(box[0]), 0), max(int(box[1]), 0)
            u1, v1 = min(int(math.ceil(box[2])) + 1, W), min(int(math.ceil(box[3])) + 1, H)
            clipped = np.array([max(box[0], 0), max(box[1], 0), min(box[2], W - 1),
                                min(box[3], H - 1)])
            if u0 >= u1 or v0 >= v1:
                infos.append((rp, None))
                continue
            aa, bb = a[:, u0:u1], b[v0:v1, :]
            # body cylinder: (Z - px)^2 + (Z a + py)^2 = r^2 (robot y = -Z a)
            qa = 1 + aa**2
            qb = -2 * px + 2 * aa * py
            qc = px**2 + py**2 - person.radius**2
            disc = qb**2 - 4 * qa * qc
            with np.errstate(invalid="ignore"):
                zc = (-qb - np.sqrt(disc)) / (2 * qa)
            height_at = m.height - zc * bb
            body_top = person.height - 2 * person.head_radius
            hit_body = (disc >= 0) & (height_at >= 0) & (height_at <= body_top)
            zb = np.where(hit_body, zc, np.inf)
            # head sphere centred at (px, py, hz)
            hz = person.height - person.head_radius
            dz = m.height - hz
            sa = 1 + aa**2 + bb**2
            sb = -2 * px + 2 * aa * py - 2 * bb * dz
            sc = px**2 + py**2 + dz**2 - person.head_radius**2
            sd = sb**2 - 4 * sa * sc
            with np.errstate(invalid="ignore"):
                zh = np.where(sd >= 0, (-sb - np.sqrt(np.maximum(sd, 0))) / (2 * sa), np.inf)
            zp = np.minimum(zb, zh)
            region = depth[v0:v1, u0:u1]
            closer = zp < region
            region[closer] = zp[closer]
            owner[v0:v1, u0:u1][closer] = k
            head_px[v0:v1, u0:u1][closer] = (zh < zb)[closer]
            nx = np.clip((aa * zp + py) / person.radius, -1, 1)   # lateral shading
            shade[v0:v1, u0:u1][closer] = (1.0 - 0.5 * nx**2)[closer]
            infos.append((rp, (clipped, int(np.count_nonzero(np.isfinite(zp))), zh < zb)))
        color = self._colour(depth, owner, shade, head_px)
        truth = self._truth(t, odo, infos, owner)
        noisy = self._degrade(depth)
        frame = RGBDFrame(color, noisy.astype(np.float32), K, t, odo)
        return frame, truth

    def _colour(self, depth: np.ndarray, owner: np.ndarray, shade: np.ndarray,
                head_px: np.ndarray) -> np.ndarray:
        H, W = owner.shape
        ground = np.isfinite(depth) & (owner < 0)
        img = np.full((H, W, 3), (200, 170, 140), np.uint8)           # sky / wall
        checker = ((np.floor(np.where(ground, depth, 0) * 2).astype(int)) % 2) * 25
        g = (110 + checker).astype(np.uint8)
        img[ground] = np.stack([g, g, g], -1)[ground]
        for k, person in enumerate(self.people):
            mask = owner == k
            if not mask.any():
                continue
            c = np.array(person.color or _rgb(person.id), np.float32)
            img[mask] = np.clip(shade[mask, None] * c, 0, 255).astype(np.uint8)
            skin = mask & head_px
            img[skin] = np.clip(shade[skin, None] * [120.0, 160.0, 215.0], 0, 255
                                ).astype(np.uint8)
        return img

    def _truth(self, t: float, odo: Odometry, infos, owner: np.ndarray) -> FrameTruth:
        people = []
        for k, (person, (rp, info)) in enumerate(zip(self.people, infos, strict=True)):
            yaw = person.yaw
            f_world_dir = np.array([math.cos(yaw), math.sin(yaw), 0.0])
            head = np.append(person.at(t), person.height - person.head_radius)
            nose_world = head + person.head_radius * f_world_dir
            face_cam, lms = None, None
            if info is None:
                box, visible = np.zeros(4), 0.0
            else:
                box, total, _ = info
                visible = float(np.count_nonzero(owner == k)) / max(total, 1)
                rel_yaw = yaw - odo.yaw
                f_robot = np.array([math.cos(rel_yaw), math.sin(rel_yaw), 0.0])
                nose_r = np.append(self._to_robot(odo, nose_world[:2]), nose_world[2])
                nose_opt = self._optical(nose_r)
                f_opt = np.array([-f_robot[1], -f_robot[2], f_robot[0]])
                if float(f_opt @ -nose_opt) > 0:                   # face turned to the camera
                    z_axis = -f_opt
                    y_axis = np.array([0.0, 1.0, 0.0])
                    x_axis = np.cross(y_axis, z_axis)
                    R = np.column_stack([x_axis, y_axis, z_axis])
                    lms = self._project((R @ FACE_MODEL.T).T + nose_opt)
                    face_cam = FacePose(nose_opt, f_opt)
            people.append(PersonTruth(
                id=person.id, position=person.at(t), velocity=np.asarray(person.velocity, float),
                robot_position=rp, box=box, visible=visible,
                face_world=(nose_world, f_world_dir), face_camera=face_cam, landmarks=lms))
        return FrameTruth(t, odo, people)

    def _degrade(self, depth: np.ndarray) -> np.ndarray:
        n, rng = self.noise, self._rng
        H, W = depth.shape
        out = depth.copy()
        finite = np.isfinite(out)
        sigma = n.sigma0 + n.k * np.where(finite, out, 0.0) ** 2
        out = np.where(finite, out + rng.normal(0.0, 1.0, out.shape) * sigma, 0.0)
        out[(out > n.max_range) | (out < 0)] = 0.0
        if n.edge_band > 0:
            jump = np.zeros((H, W), bool)
            d = np.where(finite, depth, 1e3)
            jump[:, 1:] |= np.abs(np.diff(d, axis=1)) > 0.3
            if n.edge_band > 1:
                jump = cv2.dilate(jump.astype(np.uint8), np.ones((1, n.edge_band), np.uint8)
                                  ).astype(bool)
            out[jump] = 0.0
        if n.dropout > 0:
            out[rng.random((H, W)) < n.dropout] = 0.0
        for _ in range(n.hole_blobs):
            cx, cy = rng.integers(0, W), rng.integers(0, H)
            r = int(rng.integers(3, 12))
            out[max(cy - r, 0):cy + r, max(cx - r, 0):cx + r] = 0.0
        return out


class OracleFaces:
    """A face estimator from the renderer's landmarks (with pixel noise) through PnP.

    Exercises the same head-pose and frame conversions as :class:`MediaPipeFaces` without a
    neural network: the landmarks of the ground-truth person whose box best overlaps the given
    box are perturbed by ``pixel_noise`` and passed to :func:`head_pose`.
    """

    def __init__(self, truth: FrameTruth, pixel_noise: float = 0.5, seed: int = 0) -> None:
        self.truth = truth
        self.pixel_noise = float(pixel_noise)
        self._rng = np.random.default_rng(seed)

    def estimate(self, color, depth, box, intrinsics, track_id) -> FacePose | None:
        from .tracking import iou_matrix

        cands = [p for p in self.truth.people if p.landmarks is not None and p.visible > 0]
        if not cands:
            return None
        iou = iou_matrix(np.asarray(box)[None], np.array([p.box for p in cands]))[0]
        best = cands[int(np.argmax(iou))]
        if iou.max() < 0.3:
            return None
        lms = best.landmarks + self._rng.normal(0, self.pixel_noise, best.landmarks.shape)
        return head_pose(lms, intrinsics, depth)


class SyntheticSource:
    """Frames of a scene at ``fps`` for ``n_frames``; iterating yields ``RGBDFrame``.

    ``truths`` keeps the ground truth of every yielded frame.
    """

    def __init__(self, scene: SyntheticScene, fps: float = 15.0, n_frames: int = 30) -> None:
        self.scene, self.fps, self.n_frames = scene, float(fps), int(n_frames)
        self.truths: list[FrameTruth] = []

    def __iter__(self) -> Iterator[RGBDFrame]:
        for k in range(self.n_frames):
            frame, truth = self.scene.render(k / self.fps)
            self.truths.append(truth)
            yield frame


def demo_scene(n_frames: int = 60, fps: float = 15.0) -> SyntheticSource:
    """A small demo: a walking pair talking to each other, a crossing walker, a static trio."""
    people = [
        SyntheticPerson(1, (4.0, 1.6), (0.0, -0.6), face_yaw=-math.pi / 2 + 0.6),
        SyntheticPerson(2, (4.0, 2.3), (0.0, -0.6), face_yaw=-math.pi / 2 - 0.6),
        SyntheticPerson(3, (6.0, -2.0), (0.0, 0.8)),
        SyntheticPerson(4, (7.0, -0.8), face_yaw=math.pi),
        SyntheticPerson(5, (7.4, -0.2), face_yaw=math.pi),
        SyntheticPerson(6, (7.6, -0.9), face_yaw=math.pi),
    ]
    scene = SyntheticScene(people, robot_velocity=(0.2, 0.0))
    return SyntheticSource(scene, fps, n_frames)
