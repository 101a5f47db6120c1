"""The serialized ``trajectory_msgs/JointTrajectory`` of a plan, written from numpy arrays.

Why hand-written: rclpy builds a JointTrajectory from one Python ``JointTrajectoryPoint``
object per point (three ``array('d')`` sequences and a Duration each), then converts every one
of them to C and serializes it again: ~2.5 ms for a 197-point plan, on the path from the hit
request to the published trajectory. The points of a plan all have the same shape (positions,
velocities, accelerations: J doubles each, no effort, a time_from_start), so the CDR bytes
of all of them are one strided numpy array, written in a few assignments. rclpy's
``Publisher.publish`` takes these bytes as they are (``publish_raw``); subscribers receive an
ordinary message. Pure numpy: no rclpy here (the node publishes the bytes).

The encoding is plain CDR (XCDR1, little endian), what rmw_fastrtps and rmw_cyclonedds
write for ``trajectory_msgs/JointTrajectory``: a 4-byte encapsulation header (0x0001: CDR
little endian), then, aligned to their size relative to the byte after that header,

  header        int32 stamp.sec, uint32 stamp.nanosec, string frame_id
  joint_names   uint32 count, then per name: uint32 length (bytes + NUL), UTF-8 bytes, NUL
  points        uint32 count, then per point: positions, velocities, accelerations
                (uint32 count, doubles aligned to 8), effort (uint32 0), time_from_start
                (int32 sec, uint32 nanosec)

Strings and counts align to 4, doubles to 8, so a point that starts at an offset of 0 mod 8
has 4 more padding bytes than one at 4 mod 8, and every point after the first starts at
4 mod 8: the first point is written on its own, the others as one structured array.
"""

from __future__ import annotations

import struct

import numpy as np

#: CDR little endian, options 0 (rmw_fastrtps, rmw_cyclonedds)
ENCAPSULATION = b"\x00\x01\x00\x00"
INT32 = (-(2**31), 2**31 - 1)
SEQUENCES = ("positions", "velocities", "accelerations")


def _align(offset: int, size: int) -> int:
    return -(-offset // size) * size


def _put_string(out: bytearray, s: str) -> None:
    """A CDR string at the end of ``out`` (aligned to 4 from ``out``'s start)."""
    out.extend(b"\0" * (_align(len(out), 4) - len(out)))
    raw = s.encode("utf-8")
    out.extend(struct.pack("<I", len(raw) + 1))
    out.extend(raw)
    out.append(0)


def point_layout(offset: int, joints: int) -> tuple[dict[str, int], int]:
    """Where the fields of one JointTrajectoryPoint with ``joints`` values per sequence lie
    when it starts at ``offset`` (from the byte after the encapsulation header), relative to
    that start, and its size. Keys: ``<sequence>_count``, ``<sequence>`` (the doubles),
    ``effort_count``, ``sec``, ``nanosec``."""
    if joints < 1:
        raise ValueError(f"joints must be >= 1, got {joints}")
    fields, o = {}, offset
    for name in SEQUENCES:
        o = _align(o, 4)
        fields[f"{name}_count"], o = o - offset, o + 4
        o = _align(o, 8)
        fields[name], o = o - offset, o + 8 * joints
    o = _align(o, 4)
    fields["effort_count"], o = o - offset, o + 4
    fields["sec"], fields["nanosec"] = o - offset, o + 4 - offset
    return fields, o + 8 - offset


def _point_dtype(offset: int, joints: int) -> np.dtype:
    fields, size = point_layout(offset, joints)
    formats = {"sec": "<i4", "nanosec": "<u4", "effort_count": "<u4"}
    for name in SEQUENCES:
        formats[f"{name}_count"], formats[name] = "<u4", ("<f8", (joints,))
    names = list(fields)
    return np.dtype(
        {
            "names": names,
            "formats": [formats[n] for n in names],
            "offsets": [fields[n] for n in names],
            "itemsize": size,
        }
    )


def _split_ns(ns: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(sec, nanosec) of int64 nanoseconds as a builtin_interfaces Time/Duration (nanosec in
    [0, 1e9), as Python's divmod); ValueError when sec does not fit int32."""
    sec, nsec = np.divmod(ns, 1_000_000_000)
    if sec.size and (sec.min() < INT32[0] or sec.max() > INT32[1]):
        raise ValueError(f"{what}: seconds outside int32 ({int(sec.min())}..{int(sec.max())})")
    return sec, nsec


def _prefix(start_ns: int, names, frame_id: str, n_points: int) -> bytearray:
    """Header, joint names and the points count (the bytes before the first point)."""
    sec, nsec = _split_ns(np.asarray([int(start_ns)], np.int64), "header.stamp")
    out = bytearray(struct.pack("<iI", int(sec[0]), int(nsec[0])))
    _put_string(out, frame_id)
    out.extend(b"\0" * (_align(len(out), 4) - len(out)))
    out.extend(struct.pack("<I", len(names)))
    for name in names:
        _put_string(out, name)
    out.extend(b"\0" * (_align(len(out), 4) - len(out)))
    out.extend(struct.pack("<I", n_points))
    return out


def _fill(points: np.ndarray, joints: int, sec, nsec, q, qd, qdd) -> None:
    for name in SEQUENCES:
        points[f"{name}_count"] = joints
    points["positions"], points["velocities"], points["accelerations"] = q, qd, qdd
    points["sec"], points["nanosec"] = sec, nsec


def encode_points(
    start_ns: int, times_from_start_ns, positions, velocities, accelerations, names, frame_id: str = ""
) -> bytes:
    """The serialized JointTrajectory (module docstring): header.stamp = ``start_ns``, one point
    per row of ``positions, velocities, accelerations (N, J)`` at ``times_from_start_ns (N,)``
    (int ns), no effort. ValueError for mismatched shapes or times beyond int32 seconds."""
    tfs = np.asarray(times_from_start_ns, dtype=np.int64).reshape(-1)
    q, qd, qdd = (np.asarray(a, dtype=np.float64) for a in (positions, velocities, accelerations))
    n = tfs.size
    joints = q.shape[1] if q.ndim == 2 else len(names)
    for label, a in zip(SEQUENCES, (q, qd, qdd)):
        if a.shape != (n, joints):
            raise ValueError(f"{label}: shape {a.shape}, expected ({n}, {joints})")
    sec, nsec = _split_ns(tfs, "time_from_start")
    prefix = _prefix(start_ns, list(names), frame_id, n)
    first = len(prefix)  # the first point's offset (after the encapsulation header)
    rest_offset = first + point_layout(first, joints)[1] if n else first
    rest_dtype = _point_dtype(rest_offset, joints)
    total = rest_offset + max(n - 1, 0) * rest_dtype.itemsize
    buf = np.zeros(len(ENCAPSULATION) + total, np.uint8)
    buf[: len(ENCAPSULATION)] = np.frombuffer(ENCAPSULATION, np.uint8)
    data = buf[len(ENCAPSULATION) :]
    data[:first] = np.frombuffer(bytes(prefix), np.uint8)
    if n:
        head = np.ndarray((1,), _point_dtype(first, joints), data, first)
        _fill(head, joints, sec[:1], nsec[:1], q[:1], qd[:1], qdd[:1])
        if rest_dtype.itemsize != point_layout(rest_offset + rest_dtype.itemsize, joints)[1]:
            raise AssertionError("CDR point layout is not periodic")  # cannot happen: 4 mod 8 repeats
        body = np.ndarray((n - 1,), rest_dtype, data, rest_offset)
        _fill(body, joints, sec[1:], nsec[1:], q[1:], qd[1:], qdd[1:])
    return buf.tobytes()


def encode(arrays, names, frame_id: str = "") -> bytes:
    """:func:`encode_points` of a ``TrajectoryArrays`` (volley_planner.online.decision)."""
    return encode_points(
        arrays.start_ns,
        arrays.times_from_start_ns,
        arrays.positions,
        arrays.velocities,
        arrays.accelerations,
        names,
        frame_id,
    )
