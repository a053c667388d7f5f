"""ROS 2 message definitions (``ros2msg`` schema text) of the standard types ssrl records.

The text is what ``ros2 bag record`` stores as an MCAP schema: the type's own fields,
then each dependency after a separator line. Only standard interfaces are used.
"""

from __future__ import annotations

_SEP = "=" * 80 + "\n"


def _join(main: str, *deps: tuple[str, str]) -> str:
    return main + "".join(f"{_SEP}MSG: {name}\n{text}" for name, text in deps)


_TIME = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n")
_HEADER = ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n")
_DIM = ("std_msgs/MultiArrayDimension", "string label\nuint32 size\nuint32 stride\n")
_LAYOUT = ("std_msgs/MultiArrayLayout", "MultiArrayDimension[] dim\nuint32 data_offset\n")
_KEYVALUE = ("diagnostic_msgs/KeyValue", "string key\nstring value\n")

MSGDEFS: dict[str, str] = {
    "std_msgs/msg/Float64MultiArray": _join("MultiArrayLayout layout\nfloat64[] data\n", _LAYOUT, _DIM),
    "std_msgs/msg/Float32MultiArray": _join("MultiArrayLayout layout\nfloat32[] data\n", _LAYOUT, _DIM),
    "std_msgs/msg/Float64": "float64 data\n",
    "std_msgs/msg/String": "string data\n",
    "sensor_msgs/msg/JointState": _join(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
        _HEADER,
        _TIME,
    ),
    "diagnostic_msgs/msg/DiagnosticStatus": _join(
        "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n"
        "byte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n",
        _KEYVALUE,
    ),
    "diagnostic_msgs/msg/DiagnosticArray": _join(
        "std_msgs/Header header\nDiagnosticStatus[] status\n",
        _HEADER,
        _TIME,
        (
            "diagnostic_msgs/DiagnosticStatus",
            "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n"
            "byte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n",
        ),
        _KEYVALUE,
    ),
    "lifecycle_msgs/msg/State": "uint8 id\nstring label\n",
}
"""Schema text per ROS 2 type name (``pkg/msg/Type``)."""


def msgdef(type_name: str) -> str:
    """Schema text of ``type_name``; raises ValueError for a type ssrl does not record."""
    try:
        return MSGDEFS[type_name]
    except KeyError:
        raise ValueError(f"no message definition for {type_name!r}; known: {', '.join(sorted(MSGDEFS))}") from None
