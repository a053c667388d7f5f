"""Conversions between ROS 2 messages and ssrl_core values, in one place."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ssrl_core.data import Transition, layout_sizes, pack_transition, unpack_transition


def to_multiarray(layout: Sequence[tuple[str, int]], data: np.ndarray) -> Float64MultiArray:
    """A ``Float64MultiArray`` whose ``layout.dim`` names the fields (label, size)."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=int(size), stride=int(size)) for label, size in layout]
    msg.data = np.asarray(data, dtype=np.float64).tolist()
    return msg


def vector_msg(label: str, values: np.ndarray) -> Float64MultiArray:
    """A one-field array message, e.g. ``action``."""
    return record_msg([(label, values)])


def record_msg(fields: Sequence[tuple[str, np.ndarray]]) -> Float64MultiArray:
    """A message of named fields, e.g. the observation record of sim_node."""
    arrays = [np.asarray(v, dtype=np.float64).ravel() for _, v in fields]
    return to_multiarray([(name, a.size) for (name, _), a in zip(fields, arrays)], np.concatenate(arrays))


def fields_from_msg(msg: Float64MultiArray) -> dict[str, np.ndarray]:
    """Named fields of a message built by :func:`record_msg` (or a plain array: one field ``data``).

    Raises:
        ValueError: the layout does not add up to the data length.
    """
    data = np.asarray(msg.data, dtype=np.float64)
    if not msg.layout.dim:
        return {"data": data}
    total = sum(d.size for d in msg.layout.dim)
    if total != data.size:
        raise ValueError(f"layout declares {total} values, message holds {data.size}")
    out, offset = {}, 0
    for d in msg.layout.dim:
        out[d.label] = data[offset: offset + d.size]
        offset += d.size
    return out


def counter_field(fields: dict[str, np.ndarray], name: str) -> int | None:
    """The one non-negative integer of field ``name`` (task, episode, step), None when absent.

    Raises:
        ValueError: the field holds no value, several, NaN/inf, a fraction or a negative or
            out-of-range number.
    """
    if name not in fields:
        return None
    values = fields[name]
    if values.size != 1:
        raise ValueError(f"field {name} must hold one value, holds {values.size}")
    value = float(values[0])
    if not np.isfinite(value) or value != int(value) or not 0 <= value < 2**53:
        raise ValueError(f"field {name} must be a non-negative integer, got {value}")
    return int(value)


def transition_msg(t: Transition) -> Float64MultiArray:
    """A transition in the layout of :mod:`ssrl_core.data`."""
    return to_multiarray(layout_sizes(t.obs.size, t.action.size), pack_transition(t))


def transition_from_msg(msg: Float64MultiArray) -> Transition:
    """Inverse of :func:`transition_msg`; raises ValueError on a malformed message."""
    return unpack_transition([(d.label, d.size) for d in msg.layout.dim], msg.data)
