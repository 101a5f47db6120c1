"""``volley render BAG --out rally.mp4``: offscreen MuJoCo video of a recorded run (issue #7).

The recorded states are put back into the cell's own MuJoCo model (volley_description's
``load_cell()``: the same model the simulator steps) and drawn from a fixed camera over the
table, one frame every 1/fps s of *sim* time (header stamps, not the bag's receive times):

- ``/sim/puck/ground_truth`` (nav_msgs/Odometry) -> the puck's qpos (``cell.puck_qpos``:
  x, y, yaw), ``/<robot>/joint_states`` -> each arm's qpos (``cell.arms[robot].qpos``), then
  ``mj_forward``; each frame takes the latest sample at or before its time. Every other
  ``/sim/<name>/ground_truth`` in the bag (a cell with several pucks, e.g. ``puck2``) is drawn
  too: the model is then built with those pucks (``load_cell(pucks=...)``, ``puck`` first);
- ``/<robot>/puck_prediction`` (nav_msgs/Path, frame `table`) and the planned paddle path,
  the forward kinematics of ``/<robot>/joint_trajectory`` positions (volley_bringup.cell_geometry),
  are added to MuJoCo's scene as capsules while they are current (the table frame is MuJoCo's
  world frame). Both are optional in the bag.

Output: a video (``.mp4``/``.mkv``/``.webm``/``.avi``/``.mov``; H.264 through the ffmpeg that
the imageio-ffmpeg wheel ships) or, for any other ``--out``, a folder of PNG frames
(``frame_00000.png`` ...), which is also the fall-back when no encoder is installed.

OpenGL: offscreen through ``MUJOCO_GL=egl`` (Mesa's EGL with the llvmpipe software driver,
Debian packages libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0, which ``make build``
installs) unless MUJOCO_GL is already set (e.g. ``MUJOCO_GL=osmesa`` with libosmesa6).

A bag that lacks the needed topics, or is not a bag, is a RenderError (a ValueError): the
``volley`` command prints it and exits with code 1, without a traceback.
"""

from __future__ import annotations

import argparse
import bisect
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from volley_common.node_runtime import stamp_ns

from .bags import BagError, BagReader
from .cell_geometry import ROBOT_RGBA, CellGeometry, GeometryInputError, HeldPath, decimate, path_end_ns
from .subcommand import add_subcommand, run_standalone

VIDEO_SUFFIXES = (".mp4", ".mkv", ".webm", ".avi", ".mov")
TRUTH_TOPIC = "/sim/puck/ground_truth"
PUCK_TRUTH = re.compile(r"/sim/([a-z][a-z0-9_]*)/ground_truth")
TYPES = {
    "ground_truth": "nav_msgs/msg/Odometry",
    "joint_states": "sensor_msgs/msg/JointState",
    "puck_prediction": "nav_msgs/msg/Path",
    "joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
}
PREDICTION_RGBA = (0.1, 0.7, 0.2, 0.9)


#: ``volley render --help``
HELP = "offscreen MuJoCo video of a recorded bag"
DESCRIPTION = (
    "Render a rosbag2 bag of the cell (puck ground truth, joint states, predicted and planned "
    "paths) with MuJoCo offscreen (MUJOCO_GL=egl unless set) at --fps of sim time to a video or "
    "a folder of PNG frames."
)


class RenderError(ValueError):
    """The bag cannot be rendered (missing topics, not a bag, bad options)."""


# ------------------------------------------------------------------------------ the bag
@dataclass
class Series:
    """Samples of one state: stamps (ns, sorted) and values (N, k)."""

    t: np.ndarray
    v: np.ndarray

    def at(self, t_ns: np.ndarray) -> np.ndarray:
        """The latest sample at or before each time (the first one before the start)."""
        idx = np.clip(np.searchsorted(self.t, t_ns, side="right") - 1, 0, len(self.t) - 1)
        return self.v[idx]


@dataclass
class Recording:
    puck: Series  # x, y, yaw of the first puck (``puck``)
    arms: dict[str, Series]  # q1..q3 per robot
    predictions: dict[str, list[HeldPath]] = field(default_factory=dict)
    plans: dict[str, list[HeldPath]] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)  # "topic: field" -> messages not usable
    pucks: dict[str, Series] = field(default_factory=dict)  # every puck by name, the first is ``puck``

    def __post_init__(self):
        self.pucks = self.pucks or {"puck": self.puck}

    @property
    def start_ns(self) -> int:
        """The first instant at which every state is known."""
        return int(max([s.t[0] for s in self.pucks.values()] + [s.t[0] for s in self.arms.values()]))

    @property
    def end_ns(self) -> int:
        """The last instant at which every state is still recorded."""
        return int(min([s.t[-1] for s in self.pucks.values()] + [s.t[-1] for s in self.arms.values()]))


def read_bag(
    bag: str | os.PathLike, geo: CellGeometry, robots=("left", "right"), prediction_horizon: float = 2.0
) -> Recording:
    """Read the states and plans of ``robots`` from a rosbag2 bag (directory with
    metadata.yaml) with :class:`bags.BagReader`."""
    path = Path(bag)
    if not path.exists():
        raise RenderError(f"{path}: no such bag")
    try:
        reader = BagReader(path)
    except BagError as err:
        raise RenderError(f"{path}: not a readable rosbag2 bag ({str(err).removeprefix(f'bag {path}: ')})") from None
    with reader:
        truths, topics = _bag_topics(path, reader.topics, robots)
        samples = _Samples(geo, robots, truths, int(prediction_horizon * 1e9))
        for m in reader.messages(topics):
            if m.error is not None:  # a corrupt message: count it, go on
                samples.skip(f"{m.topic}: CDR ({m.error})")
                continue
            try:
                samples.add(m.topic, m.msg)
            except GeometryInputError as err:
                samples.skip(f"{m.topic}: {err.field}")
    return samples.recording(path)


def _bag_topics(path: Path, topics: dict, robots) -> tuple[dict, list]:
    """(ground-truth topic -> puck name, topics to read) for ``robots`` from the bag's
    ``topics`` (topic -> (type, count)); RenderError when a needed topic has no messages or a
    topic has another type than the one drawn."""
    counts = {t: n for t, (_, n) in topics.items()}
    needed = {TRUTH_TOPIC: TYPES["ground_truth"]}
    needed.update({f"/{r}/joint_states": TYPES["joint_states"] for r in robots})
    # Further pucks: every other /sim/<name>/ground_truth with messages, after ``puck``.
    needed.update(
        {t: TYPES["ground_truth"] for t in sorted(counts) if PUCK_TRUTH.fullmatch(t) and t != TRUTH_TOPIC and counts[t]}
    )
    optional = {f"/{r}/puck_prediction": TYPES["puck_prediction"] for r in robots}
    optional.update({f"/{r}/joint_trajectory": TYPES["joint_trajectory"] for r in robots})
    missing = [t for t in needed if counts.get(t, 0) == 0]
    if missing:
        have = ", ".join(f"{t} ({n})" for t, n in sorted(counts.items())) or "none"
        raise RenderError(
            f"{path}: no messages on {', '.join(missing)}; needed: {', '.join(needed)}. "
            f"Topics in the bag (messages): {have}"
        )
    for topic, want in {**needed, **optional}.items():
        if topic in topics and topics[topic][0] != want:
            raise RenderError(f"{path}: {topic} has type {topics[topic][0]}, expected {want}")
    truths = {t: PUCK_TRUTH.fullmatch(t).group(1) for t in needed if PUCK_TRUTH.fullmatch(t)}
    return truths, [*needed, *optional]


def _puck_pose(msg) -> tuple[float, float, float]:
    """(x, y, yaw) of a ground-truth Odometry."""
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    yaw = math.atan2(2 * (o.w * o.z + o.x * o.y), 1 - 2 * (o.y * o.y + o.z * o.z))
    if not all(math.isfinite(v) for v in (p.x, p.y, yaw)):
        raise GeometryInputError("pose.pose", "contains NaN or inf")
    return (p.x, p.y, yaw)


def _plan_path(geo: CellGeometry, robot: str, msg) -> HeldPath:
    """The paddle path of a JointTrajectory (forward kinematics of its positions)."""
    ts, pts = geo.trajectory_points(robot, msg.joint_names, msg.points)
    start = stamp_ns(msg.header.stamp)
    return HeldPath(pts, start, start + int(round(ts[-1] * 1e9)))


def _prediction_path(geo: CellGeometry, msg, horizon_ns: int) -> HeldPath:
    """A puck_prediction Path (frame ``table``) as points held until its last pose time."""
    if msg.header.frame_id != "table":
        raise GeometryInputError("header.frame_id", f"{msg.header.frame_id!r}, expected 'table'")
    pts = np.array(
        [(ps.pose.position.x, ps.pose.position.y, ps.pose.position.z or geo.surface_z) for ps in msg.poses], float
    ).reshape(-1, 3)
    if not np.all(np.isfinite(pts)):
        raise GeometryInputError("poses", "contains NaN or inf")
    start = stamp_ns(msg.header.stamp)
    return HeldPath(pts, start, path_end_ns(start, [stamp_ns(ps.header.stamp) for ps in msg.poses], horizon_ns))


class _Samples:
    """What :func:`read_bag` collects, message by message, into a :class:`Recording`."""

    def __init__(self, geo: CellGeometry, robots, truths: dict, horizon_ns: int):
        self.geo, self.robots, self.truths, self.horizon_ns = geo, tuple(robots), truths, horizon_ns
        self.pucks = {n: ([], []) for n in truths.values()}  # name -> (stamps, values)
        self.arms = {r: ([], []) for r in robots}
        self.predictions = {r: [] for r in robots}
        self.plans = {r: [] for r in robots}
        self.skipped: dict[str, int] = {}
        kinds = ("joint_states", "puck_prediction", "joint_trajectory")
        self.topic_robot = {f"/{r}/{k}": (r, k) for r in robots for k in kinds}

    def skip(self, key: str) -> None:
        self.skipped[key] = self.skipped.get(key, 0) + 1

    def add(self, topic: str, msg) -> None:
        """Take one decoded message; GeometryInputError if it is not usable."""
        if topic in self.truths:
            pose = _puck_pose(msg)
            t, v = self.pucks[self.truths[topic]]
            t.append(stamp_ns(msg.header.stamp))
            v.append(pose)
            return
        robot, kind = self.topic_robot[topic]
        if kind == "joint_states":
            t, v = self.arms[robot]
            v.append(self.geo.joint_vector(robot, msg.name, msg.position))
            t.append(stamp_ns(msg.header.stamp))
        elif kind == "joint_trajectory":
            self.plans[robot].append(_plan_path(self.geo, robot, msg))
        else:
            self.predictions[robot].append(_prediction_path(self.geo, msg, self.horizon_ns))

    def recording(self, path: Path) -> Recording:
        """The samples sorted by stamp; RenderError if a needed topic had no usable message."""
        for topic, (t, _) in [(t, self.pucks[n]) for t, n in self.truths.items()] + [
            (f"/{r}/joint_states", self.arms[r]) for r in self.robots
        ]:
            if not t:
                raise RenderError(f"{path}: no usable message on {topic} (skipped: {self.skipped})")
        pucks = {n: _series(*tv) for n, tv in self.pucks.items()}
        return Recording(
            puck=pucks["puck"],
            pucks=pucks,
            arms={r: _series(*tv) for r, tv in self.arms.items()},
            predictions={r: sorted(v, key=lambda h: h.start_ns) for r, v in self.predictions.items()},
            plans={r: sorted(v, key=lambda h: h.start_ns) for r, v in self.plans.items()},
            skipped=self.skipped,
        )


def _series(t, v) -> Series:
    t = np.asarray(t, np.int64)
    order = np.argsort(t, kind="stable")
    return Series(t[order], np.asarray(v, float)[order])


def frame_times(start_ns: int, end_ns: int, fps: float) -> np.ndarray:
    """Frame instants start, start + 1/fps, ... up to end (inclusive), in ns of sim time."""
    step = 1e9 / fps
    n = int(math.floor((end_ns - start_ns) / step + 1e-9)) + 1 if end_ns >= start_ns else 0
    return start_ns + np.round(np.arange(n) * step).astype(np.int64)


def current(paths: list[HeldPath], t_ns: int, linger_ns: int) -> HeldPath | None:
    """The latest path issued at or before ``t_ns``, if it is still to be drawn."""
    i = bisect.bisect_right([p.start_ns for p in paths], t_ns) - 1
    if i < 0 or not paths[i].visible(t_ns, linger_ns):
        return None
    return paths[i]


# ------------------------------------------------------------------------------ drawing
def ensure_gl_backend() -> str:
    """Offscreen OpenGL: MUJOCO_GL=egl unless the caller chose a backend. Must run before
    MuJoCo's GL context module is imported."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    return os.environ["MUJOCO_GL"]


class SceneRenderer:
    """MuJoCo offscreen renderer of the cell with path overlays."""

    def __init__(self, cell, width: int, height: int, camera: str = "overhead", path_radius: float = 0.006):
        import mujoco

        self.mujoco = mujoco
        self.cell = cell
        self.model = cell.model
        self.data = cell.make_data()
        if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            raise RenderError(f"--camera: the cell model has no camera {camera!r}")
        self.camera = camera
        self.path_radius = path_radius
        gl = os.environ.get("MUJOCO_GL", "")
        try:
            self.renderer = mujoco.Renderer(self.model, height=height, width=width)
        except ValueError as err:  # larger than the model's offscreen buffer
            raise RenderError(f"--width/--height: {err}") from None
        except Exception as err:  # noqa: BLE001 - no GL context: say what to install
            raise RenderError(
                f"no offscreen OpenGL context with MUJOCO_GL={gl!r}: {err}. Install Debian's libegl1 libegl-mesa0 "
                "libgl1-mesa-dri libopengl0 (make build does), or set MUJOCO_GL=osmesa with libosmesa6"
            ) from None

    def close(self) -> None:
        self.renderer.close()

    def _add_polyline(self, pts: np.ndarray, rgba) -> None:
        mj = self.mujoco
        scn = self.renderer.scene
        rgba = np.asarray(rgba, np.float32)
        for a, b in zip(pts[:-1], pts[1:]):
            if scn.ngeom >= scn.maxgeom:
                return
            if np.allclose(a, b):
                continue
            g = scn.geoms[scn.ngeom]
            mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
            mj.mjv_connector(g, mj.mjtGeom.mjGEOM_CAPSULE, self.path_radius, np.asarray(a, float), np.asarray(b, float))
            scn.ngeom += 1

    def render(self, puck_qpos, arm_q: dict, overlays=()) -> np.ndarray:
        """RGB image (H, W, 3) uint8 of the cell in this state; ``puck_qpos``: the first puck's
        (x, y, yaw) or a dict puck name -> (x, y, yaw); ``overlays``: (points, rgba)."""
        d = self.data
        for name, q in puck_qpos.items() if isinstance(puck_qpos, dict) else [(self.cell.pucks[0], puck_qpos)]:
            d.qpos[self.cell.puck_index(name).qpos] = q
        for r, q in arm_q.items():
            d.qpos[self.cell.arms[r].qpos] = q
        d.qvel[:] = 0.0
        self.mujoco.mj_forward(self.model, d)
        self.renderer.update_scene(d, camera=self.camera)
        for pts, rgba in overlays:
            self._add_polyline(pts, rgba)
        return self.renderer.render()


def _label(img: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im)
    draw.rectangle((0, 0, 8 + 7 * len(text), 18), fill=(0, 0, 0))
    draw.text((4, 3), text, fill=(255, 255, 255))
    return np.asarray(im)


# ------------------------------------------------------------------------------ output
class FrameSink:
    """Where frames go: an H.264 video (imageio-ffmpeg) or a folder of PNGs."""

    def __init__(self, out: Path, width: int, height: int, fps: float, log=sys.stderr):
        self.out, self.kind, self._gen = out, "frames", None
        if out.suffix.lower() in VIDEO_SUFFIXES:
            try:
                import imageio_ffmpeg
            except ImportError:
                self.out = out.with_suffix("")
                self.out = self.out.with_name(self.out.name + "_frames")
                print(
                    f"volley render: no video encoder (imageio-ffmpeg) installed: writing PNG frames to {self.out}/",
                    file=log,
                )
            else:
                out.parent.mkdir(parents=True, exist_ok=True)
                self.kind = "video"
                self._gen = imageio_ffmpeg.write_frames(
                    str(out),
                    (width, height),
                    fps=fps,
                    codec="libx264",
                    pix_fmt_out="yuv420p",
                    quality=8,
                    macro_block_size=1,
                    ffmpeg_log_level="error",
                )
                self._gen.send(None)
        if self.kind == "frames":
            self.out.mkdir(parents=True, exist_ok=True)
            for old in self.out.glob("frame_*.png"):
                old.unlink()
        self.count = 0

    def write(self, img: np.ndarray) -> None:
        if self._gen is not None:
            self._gen.send(np.ascontiguousarray(img))
        else:
            from PIL import Image

            Image.fromarray(img).save(self.out / f"frame_{self.count:05d}.png", compress_level=1)
        self.count += 1

    def close(self) -> None:
        if self._gen is not None:
            self._gen.close()
            self._gen = None


class Progress:
    """A plain-text progress bar on stderr (one line rewritten on a terminal, a line per
    10 % otherwise)."""

    def __init__(self, total: int, stream=sys.stderr, width: int = 30):
        self.total, self.stream, self.width = max(total, 1), stream, width
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.t0 = time.monotonic()
        self._last, self._decile = -1.0, -1

    def update(self, done: int, sim_t: float) -> None:
        now = time.monotonic()
        decile = 10 * done // self.total
        if done < self.total and (now - self._last < 0.25 if self.tty else decile == self._decile):
            return
        self._last, self._decile = now, decile
        fill = self.width * done // self.total
        rate = done / max(now - self.t0, 1e-9)
        line = (
            f"render [{'#' * fill}{'.' * (self.width - fill)}] {done}/{self.total} frames, "
            f"t={sim_t:.2f} s sim, {rate:.1f} frames/s"
        )
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n", file=self.stream, flush=True)
        if self.tty and done >= self.total:
            print(file=self.stream, flush=True)


@dataclass
class RenderResult:
    out: Path
    kind: str  # "video" or "frames"
    frames: int
    width: int
    height: int
    fps: float
    sim_start: float
    sim_end: float
    wall_seconds: float
    skipped: dict

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.wall_seconds if self.wall_seconds > 0 else float("inf")


def render_bag(
    bag,
    out,
    *,
    fps: float = 50.0,
    width: int = 640,
    height: int = 480,
    camera: str = "overhead",
    robots=("left", "right"),
    plan_linger: float = 0.5,
    prediction_horizon: float = 2.0,
    label: bool = True,
    cell_file: str | None = None,
    progress: bool = True,
    log=sys.stderr,
) -> RenderResult:
    """Render ``bag`` to ``out`` (video or PNG folder); see the module docstring."""
    if not 1.0 <= fps <= 1000.0:
        raise RenderError(f"--fps: {fps} is outside [1, 1000]")
    if width < 16 or height < 16 or width % 2 or height % 2:
        raise RenderError(f"--width/--height: {width}x{height}; both must be even and at least 16")
    ensure_gl_backend()
    t0 = time.monotonic()
    cell, rec = _cell_and_recording(bag, robots, prediction_horizon, cell_file)
    times = frame_times(rec.start_ns, rec.end_ns, fps)
    if len(times) == 0:
        raise RenderError(f"{bag}: the states never overlap in time (nothing to render)")
    scene = SceneRenderer(cell, width, height, camera)
    sink = FrameSink(Path(out), width, height, fps, log=log)
    bar = Progress(len(times), log) if progress else None
    try:
        _draw_frames(scene, sink, rec, times, robots, int(plan_linger * 1e9), label, bar)
    finally:
        sink.close()
        scene.close()
    return RenderResult(
        out=sink.out,
        kind=sink.kind,
        frames=sink.count,
        width=width,
        height=height,
        fps=fps,
        sim_start=rec.start_ns / 1e9,
        sim_end=rec.end_ns / 1e9,
        wall_seconds=time.monotonic() - t0,
        skipped=rec.skipped,
    )


def _cell_and_recording(bag, robots, prediction_horizon: float, cell_file: str | None):
    """(the cell's MuJoCo model with the bag's pucks, the recording of ``robots``)."""
    from volley_description import ROBOTS, load_cell

    unknown = [r for r in robots if r not in ROBOTS]
    if unknown:
        raise RenderError(f"--robots: unknown {unknown}; expected some of {ROBOTS}")
    cell = load_cell(cell_file or None)
    rec = read_bag(bag, CellGeometry(cell), robots, prediction_horizon)
    if list(rec.pucks) != list(cell.pucks):
        try:
            cell = load_cell(cell_file or None, pucks=list(rec.pucks))
        except ValueError as err:
            raise RenderError(f"{bag}: cannot draw the pucks {list(rec.pucks)}: {err}") from None
    return cell, rec


def _draw_frames(scene, sink, rec: Recording, times, robots, linger_ns: int, label: bool, bar) -> None:
    """One frame per time: the state then, with the current predictions and plans."""
    pucks = {n: s.at(times) for n, s in rec.pucks.items()}
    arms = {r: s.at(times) for r, s in rec.arms.items()}
    for k, t in enumerate(times):
        overlays = []
        for r in robots:
            pred = current(rec.predictions.get(r, []), int(t), linger_ns)
            if pred is not None and len(pred.points) >= 2:
                overlays.append((decimate(pred.points, 300), PREDICTION_RGBA))
            plan = current(rec.plans.get(r, []), int(t), linger_ns)
            if plan is not None and len(plan.points) >= 2:
                overlays.append((decimate(plan.points, 300), (*ROBOT_RGBA[r][:3], 0.7)))
        img = scene.render({n: v[k] for n, v in pucks.items()}, {r: a[k] for r, a in arms.items()}, overlays)
        if label:
            img = _label(img, f"t = {t / 1e9:7.3f} s")
        sink.write(img)
        if bar:
            bar.update(k + 1, t / 1e9)


# ------------------------------------------------------------------------------ command line
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="rosbag2 bag directory (metadata.yaml + MCAP), e.g. from volley bag record")
    p.add_argument(
        "--out",
        default="rally.mp4",
        metavar="PATH",
        help="video file (.mp4/.mkv/.webm/.avi/.mov) or a folder for PNG frames (default rally.mp4)",
    )
    p.add_argument("--fps", type=float, default=50.0, help="frames per second of sim time (default 50)")
    p.add_argument("--width", type=int, default=640, help="image width in pixels, even (default 640, max 1280)")
    p.add_argument("--height", type=int, default=480, help="image height in pixels, even (default 480, max 960)")
    p.add_argument("--camera", default="overhead", help="camera of the cell's MuJoCo model (default overhead)")
    p.add_argument("--robots", nargs="+", default=["left", "right"], help="arms in the bag (default: left right)")
    p.add_argument(
        "--plan-linger",
        type=float,
        default=0.5,
        metavar="S",
        help="draw a planned paddle path until S sim seconds after its last point (default 0.5)",
    )
    p.add_argument(
        "--prediction-horizon",
        type=float,
        default=2.0,
        metavar="S",
        help="draw a predicted path without pose times for S sim seconds (default 2)",
    )
    p.add_argument("--no-label", action="store_true", help="no sim-time label in the corner")
    p.add_argument("--cell", default=None, metavar="YAML", help="cell.yaml (default: volley_description's)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def cmd_render(args: argparse.Namespace) -> int:
    res = render_bag(
        args.bag,
        args.out,
        fps=args.fps,
        width=args.width,
        height=args.height,
        camera=args.camera,
        robots=tuple(args.robots),
        plan_linger=args.plan_linger,
        prediction_horizon=args.prediction_horizon,
        label=not args.no_label,
        cell_file=args.cell,
        progress=not args.quiet,
    )
    where = f"{res.out}" if res.kind == "video" else f"{res.out}/frame_*.png"
    print(
        f"rendered {res.frames} frames ({res.width}x{res.height}, {res.fps:g} fps of sim time, "
        f"t={res.sim_start:.3f}-{res.sim_end:.3f} s) to {where} in {res.wall_seconds:.1f} s "
        f"({res.frames_per_second:.1f} frames/s)"
    )
    if res.skipped:
        print(f"skipped unusable messages: {res.skipped}", file=sys.stderr)
    return 0


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``render`` subcommand to the ``volley`` command's subparsers."""
    return add_subcommand(subparsers, "render", add_arguments, cmd_render, help=HELP, description=DESCRIPTION)


def main(argv: list[str] | None = None) -> int:
    return run_standalone("render", register, argv)  # RenderError and bad options: one line, exit 1


if __name__ == "__main__":
    raise SystemExit(main())
