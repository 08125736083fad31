"""ROS 2 (Jazzy) message definitions as text, for recordings written without ROS installed.

An MCAP file of the ``ros2`` profile stores each topic's schema as the ``.msg`` text of its
type followed by every type it uses, each after a line of ``=`` and ``MSG: pkg/Type`` (the
form ``ros2 bag record`` writes). The definitions below are the Jazzy ``.msg`` files with their
comments removed; ``tests/test_recording.py`` checks them against the ``.msg`` files the
``ros-jazzy-*`` wheels install, where those are present.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from types import MappingProxyType

__all__ = ["DEFINITIONS", "schema_text", "dependencies"]

#: ``pkg/Type`` -> the definition's text (fields and constants, no comments).
DEFINITIONS: Mapping[str, str] = MappingProxyType({
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation",
    "geometry_msgs/PoseArray": "std_msgs/Header header\nPose[] poses",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose",
    "geometry_msgs/PoseWithCovariance": "Pose pose\nfloat64[36] covariance",
    "geometry_msgs/Twist": "Vector3  linear\nVector3  angular",
    "geometry_msgs/TwistStamped": "std_msgs/Header header\nTwist twist",
    "geometry_msgs/TwistWithCovariance": "Twist twist\nfloat64[36] covariance",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation",
    "geometry_msgs/TransformStamped":
        "std_msgs/Header header\nstring child_frame_id\nTransform transform",
    "nav_msgs/Odometry": "std_msgs/Header header\nstring child_frame_id\n"
                         "geometry_msgs/PoseWithCovariance pose\n"
                         "geometry_msgs/TwistWithCovariance twist",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data",
    "visualization_msgs/UVCoordinate": "float32 u\nfloat32 v",
    "visualization_msgs/MeshFile": "string filename\nuint8[] data",
    "visualization_msgs/Marker": "\n".join([
        "int32 ARROW=0", "int32 CUBE=1", "int32 SPHERE=2", "int32 CYLINDER=3",
        "int32 LINE_STRIP=4", "int32 LINE_LIST=5", "int32 CUBE_LIST=6", "int32 SPHERE_LIST=7",
        "int32 POINTS=8", "int32 TEXT_VIEW_FACING=9", "int32 MESH_RESOURCE=10",
        "int32 TRIANGLE_LIST=11", "int32 ARROW_STRIP=12", "int32 ADD=0", "int32 MODIFY=0",
        "int32 DELETE=2", "int32 DELETEALL=3",
        "std_msgs/Header header", "string ns", "int32 id", "int32 type", "int32 action",
        "geometry_msgs/Pose pose", "geometry_msgs/Vector3 scale", "std_msgs/ColorRGBA color",
        "builtin_interfaces/Duration lifetime", "bool frame_locked",
        "geometry_msgs/Point[] points", "std_msgs/ColorRGBA[] colors",
        "string texture_resource", "sensor_msgs/CompressedImage texture",
        "UVCoordinate[] uv_coordinates", "string text", "string mesh_resource",
        "MeshFile mesh_file", "bool mesh_use_embedded_materials"]),
    "visualization_msgs/MarkerArray": "Marker[] markers",
    "diagnostic_msgs/KeyValue": "string key\nstring value",
    "diagnostic_msgs/DiagnosticStatus": "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n"
                                        "byte level\nstring name\nstring message\n"
                                        "string hardware_id\nKeyValue[] values",
    "diagnostic_msgs/DiagnosticArray": "std_msgs/Header header\nDiagnosticStatus[] status",
})

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}
_SEPARATOR = "=" * 80


def _short(datatype: str) -> str:
    """``nav_msgs/msg/Odometry`` -> ``nav_msgs/Odometry``."""
    parts = datatype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return f"{parts[0]}/{parts[2]}"
    if len(parts) == 2:
        return datatype
    raise KeyError(f"datatype: expected 'pkg/msg/Type', got {datatype!r}")


def _field_types(name: str) -> list[str]:
    pkg = name.split("/")[0]
    out = []
    for line in DEFINITIONS[name].splitlines():
        words = line.split()
        if not words or "=" in words[1 if len(words) > 1 else 0]:
            continue                                       # a constant
        base = re.sub(r"\[.*\]$", "", words[0])
        base = re.sub(r"<=\d+$", "", base)
        if base in _PRIMITIVES or base.startswith(("string<", "wstring<")):
            continue
        out.append(base if "/" in base else f"{pkg}/{base}")
    return out


def dependencies(datatype: str) -> list[str]:
    """Every type ``datatype`` uses, depth first, each once (``pkg/Type``)."""
    seen: list[str] = []

    def visit(name: str) -> None:
        for dep in _field_types(name):
            if dep not in seen:
                seen.append(dep)
                visit(dep)

    visit(_short(datatype))
    return seen


def schema_text(datatype: str) -> str:
    """The full ``ros2msg`` schema of ``datatype`` (``pkg/msg/Type``): its definition, then each
    dependency's after a separator and ``MSG: pkg/Type``."""
    main = _short(datatype)
    if main not in DEFINITIONS:
        raise KeyError(f"datatype: no definition for {datatype!r}; known: "
                       f"{', '.join(sorted(DEFINITIONS))}")
    parts = [DEFINITIONS[main]]
    for dep in dependencies(datatype):
        parts.append(f"{_SEPARATOR}\nMSG: {dep}\n{DEFINITIONS[dep]}")
    return "\n".join(parts) + "\n"
