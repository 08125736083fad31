"""A rosbag2 recording written with rosbags and replayed through RosbagSource."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comet_opt.perception import PerceptionPipeline
from comet_opt.perception.sources import RosbagSource, open_source
from comet_opt.perception.synthetic import SyntheticPerson, SyntheticScene


def _write_bag(path, scene, n):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    Image = ts.types["sensor_msgs/msg/Image"]
    Info = ts.types["sensor_msgs/msg/CameraInfo"]
    Odom = ts.types["nav_msgs/msg/Odometry"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    RoI = ts.types["sensor_msgs/msg/RegionOfInterest"]
    Pose = ts.types["geometry_msgs/msg/Pose"]
    PwC = ts.types["geometry_msgs/msg/PoseWithCovariance"]
    TwC = ts.types["geometry_msgs/msg/TwistWithCovariance"]
    Twist = ts.types["geometry_msgs/msg/Twist"]
    Point = ts.types["geometry_msgs/msg/Point"]
    Quat = ts.types["geometry_msgs/msg/Quaternion"]
    Vec = ts.types["geometry_msgs/msg/Vector3"]
    truths, rendered = [], []
    with Writer(path, version=8) as w:
        c_col = w.add_connection("/camera/color/image_raw", Image.__msgtype__, typestore=ts)
        c_dep = w.add_connection("/camera/aligned_depth_to_color/image_raw",
                                 Image.__msgtype__, typestore=ts)
        c_inf = w.add_connection("/camera/color/camera_info", Info.__msgtype__, typestore=ts)
        c_odo = w.add_connection("/odom", Odom.__msgtype__, typestore=ts)
        K = scene.intrinsics
        for k in range(n):
            t = k / 15.0
            frame, truth = scene.render(t)
            truths.append(truth)
            rendered.append(frame)
            ns = int(round(t * 1e9)) + 1_000_000_000
            hdr = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="cam")
            col = Image(header=hdr, height=K.height, width=K.width, encoding="rgb8",
                        is_bigendian=0, step=K.width * 3,
                        data=np.ascontiguousarray(frame.color[:, :, ::-1]).reshape(-1))
            mm = np.round(frame.depth * 1000).astype(np.uint16)
            dep = Image(header=hdr, height=K.height, width=K.width, encoding="16UC1",
                        is_bigendian=0, step=K.width * 2, data=mm.view(np.uint8).reshape(-1))
            info = Info(header=hdr, height=K.height, width=K.width, distortion_model="plumb_bob",
                        d=np.zeros(5), k=K.K.reshape(-1), r=np.eye(3).reshape(-1),
                        p=np.zeros(12), binning_x=0, binning_y=0,
                        roi=RoI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
            o = frame.odometry
            odo = Odom(header=hdr, child_frame_id="base_link",
                       pose=PwC(pose=Pose(position=Point(x=o.x, y=o.y, z=0.0),
                                          orientation=Quat(x=0.0, y=0.0, z=math.sin(o.yaw / 2),
                                                           w=math.cos(o.yaw / 2))),
                                covariance=np.zeros(36)),
                       twist=TwC(twist=Twist(linear=Vec(x=0.0, y=0.0, z=0.0),
                                             angular=Vec(x=0.0, y=0.0, z=0.0)),
                                 covariance=np.zeros(36)))
            w.write(c_odo, ns, ts.serialize_cdr(odo, Odom.__msgtype__))
            w.write(c_inf, ns, ts.serialize_cdr(info, Info.__msgtype__))
            w.write(c_col, ns, ts.serialize_cdr(col, Image.__msgtype__))
            w.write(c_dep, ns, ts.serialize_cdr(dep, Image.__msgtype__))
    return rendered, truths


def test_rosbag2_recording_replays_through_the_pipeline(tmp_path):
    pytest.importorskip("rosbags", reason="rosbags (extra [perception]) reads rosbag2")
    scene = SyntheticScene([SyntheticPerson(1, (4.0, 1.0), (0.0, -0.6)),
                            SyntheticPerson(2, (5.0, -1.0))],
                           robot_velocity=(0.3, 0.0), robot_yaw=0.2)
    bag = tmp_path / "rec"
    rendered, truths = _write_bag(bag, scene, 12)
    source = open_source(str(bag))
    assert isinstance(source, RosbagSource)
    frames = list(source)
    assert len(frames) == 12
    f0, ref = frames[0], rendered[0]
    np.testing.assert_array_equal(f0.color, ref.color)
    np.testing.assert_allclose(f0.depth, ref.depth, atol=6e-4)
    assert f0.odometry.yaw == pytest.approx(0.2)
    assert f0.intrinsics == scene.intrinsics
    pipe = PerceptionPipeline()
    for frame, truth in zip(frames, truths, strict=True):
        out = pipe.step(frame, truth.detections())
    assert len(out.people) == 2
    for p in out.people:
        err = min(np.linalg.norm(p.position - t.position) for t in truths[-1].people)
        assert err < 0.15
