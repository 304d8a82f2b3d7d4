"""Render a flight with MuJoCo's renderer, where an OpenGL backend works; else skip with a note.

MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is first imported, and a broken GL
stack can take the whole process down, so the rendering runs in a child process
(``python -m quad_mj.viz.video --worker ...``) with ``MUJOCO_GL`` set to a backend that a probe
found working: the one in ``MUJOCO_GL`` if set, else ``egl`` then ``osmesa`` (headless), then
``glfw`` where there is a display. Nothing here is required by the rest of quad_mj: without a
backend :func:`render_video` and :func:`render_frames` return None and say why.

The scene is the flight's airframe model (:func:`quad_mj.sim.model.build_spec`) posed from each
sample's position and quaternion, with the visual scene the dm_control domain uses too
(:func:`quad_mj.sim.model.add_scene`: skybox, a chequered floor, here below the lowest point of the
flight, and the goal's 0.10 m ball), plus the flown path. Cameras: ``chase`` (in the
model, follows the drone) and ``side`` (fixed, looking along +Y at the middle of the flight,
the view of the paper's XZ plots).

Outputs: an ``.mp4`` (needs ``imageio`` with ``imageio-ffmpeg``), or an ``.rrd``: the flight's
recording (:func:`quad_mj.viz.record_flight`) with the frames as JPEG images under
``/camera`` on the same ``sim_time`` timeline.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import json
import logging
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Mapping

import mujoco
import numpy as np

from quad_mj.sim.airframe import Airframe
from quad_mj.sim.model import add_scene, build_spec
from quad_mj.eval.recording import normalize_flight, record_flight

log = logging.getLogger(__name__)

PROBE_TIMEOUT_S = 60
_PROBE = ("import mujoco\n"
          "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>')\n"
          "r = mujoco.Renderer(m, 16, 16)\n"
          "d = mujoco.MjData(m); mujoco.mj_forward(m, d); r.update_scene(d); img = r.render()\n"
          "r.close()\n"
          "print('ok', img.shape)\n")


def _env_for(backend: str) -> dict:
    env = dict(os.environ)
    env["MUJOCO_GL"] = backend
    if backend in ("egl", "osmesa"):
        env["PYOPENGL_PLATFORM"] = backend
    else:
        env.pop("PYOPENGL_PLATFORM", None)
    return env


def _candidates() -> list[str]:
    if os.environ.get("MUJOCO_GL"):
        return [os.environ["MUJOCO_GL"].strip().lower()]
    if sys.platform.startswith("linux"):
        out = ["egl", "osmesa"]
        if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
            out.append("glfw")
        return out
    return ["glfw"]


@functools.lru_cache(maxsize=None)
def _probe(backend: str) -> tuple[bool, str]:
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE], env=_env_for(backend), capture_output=True,
                             text=True, timeout=PROBE_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as err:
        return False, f"{type(err).__name__}: {err}"
    if res.returncode == 0 and "ok" in res.stdout:
        return True, ""
    lines = [ln for ln in (res.stderr or res.stdout).strip().splitlines() if ln.strip()]
    return False, lines[-1] if lines else f"exit status {res.returncode}"


def gl_backend() -> tuple[str | None, str]:
    """(backend, note): the first MUJOCO_GL backend that renders here, or (None, why not).

    Probed once per process in a child process (a few seconds the first time).
    """
    notes = []
    for backend in _candidates():
        ok, why = _probe(backend)
        if ok:
            return backend, f"MUJOCO_GL={backend} works"
        notes.append(f"MUJOCO_GL={backend}: {why}")
    hint = ("; for headless rendering install EGL (apt-get install libegl1) or OSMesa "
            "(apt-get install libosmesa6, plus PyOpenGL)")
    return None, "no OpenGL backend works (" + "; ".join(notes) + ")" + hint


def mp4_writer_available() -> bool:
    return (importlib.util.find_spec("imageio") is not None
            and importlib.util.find_spec("imageio_ffmpeg") is not None)


# ---- the scene (runs in the worker) -------------------------------------------------------------

def build_scene(airframe: Airframe, position: np.ndarray, goal: np.ndarray, *, goal_radius: float = 0.10,
                path_points: int = 60):
    """The airframe's model with the shared visual scene, the flown path and a ``side`` camera.

    The scene (skybox, visual-only chequered floor, the goal's translucent ball, lights) is
    :func:`quad_mj.sim.model.add_scene`'s, the dm_control domain's too; here its floor sits below the
    lowest point of the flight and its goal marker at the flight's goal.
    """


    spec = build_spec(airframe)
    lo = min(0.0, float(position[:, 2].min()) - 0.3)
    centre = (position.max(0) + position.min(0)) / 2
    span = float(np.ptp(np.vstack([position, goal[None]]), axis=0).max())
    add_scene(spec, goal=goal, goal_radius=goal_radius, floor_height=lo, floor_center=centre[:2])
    world = spec.worldbody
    visual = dict(contype=0, conaffinity=0, group=2)
    pts = position[np.linspace(0, len(position) - 1, min(path_points, len(position))).round().astype(int)]
    for i, (a, b) in enumerate(zip(pts[:-1], pts[1:])):
        if np.linalg.norm(b - a) < 1e-6:
            continue
        world.add_geom(name=f"quad_mj_path{i}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.006, 0, 0],
                       fromto=[*map(float, a), *map(float, b)], rgba=[0.25, 0.5, 0.85, 0.8], **visual)
    distance = max(2.0, 1.25 * span + 0.6)  # fits the flight in the 45 deg field of view
    world.add_camera(name="side", pos=[float(centre[0]), float(centre[1]) - distance, float(centre[2]) + 0.3],
                     xyaxes=[1, 0, 0, 0, 0.1, 1])
    return spec.compile()


def frame_indices(time: np.ndarray, fps: float) -> np.ndarray:
    """Sample indices at (about) ``fps`` frames per second of simulated time."""
    if fps <= 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    targets = np.arange(time[0], time[-1] + 1e-9, 1.0 / fps)
    return np.unique(np.clip(np.searchsorted(time, targets - 1e-9), 0, len(time) - 1))


def _worker(job_path: str) -> int:
    job = json.loads(Path(job_path).read_text())
    data = np.load(job["arrays"])
    time, position, quat, goal = data["time"], data["position"], data["quaternion"], data["goal"]
    airframe = Airframe(**{k: tuple(v) if isinstance(v, list) else v for k, v in job["airframe"].items()})
    model = build_scene(airframe, position, goal)
    d = mujoco.MjData(model)
    width, height = int(job["width"]), int(job["height"])
    renderer = mujoco.Renderer(model, height, width)
    idx = frame_indices(time, float(job["fps"]))
    out = Path(job["out"])
    writer = None
    if job["mode"] == "mp4":
        import imageio.v2 as imageio

        writer = imageio.get_writer(str(out), fps=float(job["fps"]), codec="libx264", quality=7,
                                    macro_block_size=8)
    else:
        from PIL import Image

        out.mkdir(parents=True, exist_ok=True)
    try:
        for n, i in enumerate(idx):
            d.qpos[0:3] = position[i]
            d.qpos[3:7] = quat[i]
            d.qvel[:] = 0
            mujoco.mj_forward(model, d)
            renderer.update_scene(d, camera=job["camera"])
            frame = renderer.render()
            if writer is not None:
                writer.append_data(frame)
            else:
                Image.fromarray(frame).save(out / f"frame_{n:05d}.jpg", quality=int(job["quality"]))
    finally:
        if writer is not None:
            writer.close()
        renderer.close()
    (out.parent / (out.name + ".times.json") if job["mode"] == "mp4" else out / "times.json").write_text(
        json.dumps([float(time[i]) for i in idx]))
    return 0


# ---- the public functions -----------------------------------------------------------------------

def _run_worker(flight: Mapping, out: Path, mode: str, *, airframe, fps, width, height, camera,
                quality, timeout) -> tuple[bool, str]:
    backend, note = gl_backend()
    if backend is None:
        return False, note

    f = normalize_flight(flight)
    airframe = airframe or Airframe()
    with tempfile.TemporaryDirectory(prefix="quad_mj_video_") as tmp:
        arrays = Path(tmp) / "flight.npz"
        np.savez(arrays, time=f["time"], position=f["position"], quaternion=f["quaternion"], goal=f["goal"])
        job = {"arrays": str(arrays), "airframe": dataclasses.asdict(airframe), "fps": fps,
               "width": width, "height": height, "camera": camera, "mode": mode, "out": str(out),
               "quality": quality}
        job_path = Path(tmp) / "job.json"
        job_path.write_text(json.dumps(job))
        try:
            res = subprocess.run([sys.executable, "-m", "quad_mj.viz.video", "--worker", str(job_path)],
                                 env=_env_for(backend), capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return False, f"rendering took longer than {timeout} s"
        if res.returncode != 0:
            lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
            return False, f"the renderer failed (MUJOCO_GL={backend}): {lines[-1] if lines else res.returncode}"
    return True, backend


def render_frames(flight: Mapping, *, airframe: Airframe | None = None, fps: float = 25.0,
                  width: int = 480, height: int = 360, camera: str = "chase", quality: int = 85,
                  timeout: float = 600) -> dict | None:
    """JPEG frames of ``flight`` seen from ``camera``: ``{"time", "jpeg", "backend", ...}``.

    The dict fits :func:`quad_mj.viz.record_flight`'s ``video=`` argument. Returns None (and
    logs why) where no OpenGL backend works or the renderer fails.
    """
    with tempfile.TemporaryDirectory(prefix="quad_mj_frames_") as tmp:
        out = Path(tmp) / "frames"
        ok, info = _run_worker(flight, out, "jpeg", airframe=airframe, fps=fps, width=width,
                               height=height, camera=camera, quality=quality, timeout=timeout)
        if not ok:
            log.info("quad_mj: no video frames rendered: %s", info)
            print(f"quad_mj.viz.video: skipped: {info}", file=sys.stderr)
            return None
        times = json.loads((out / "times.json").read_text())
        files = sorted(out.glob("frame_*.jpg"))
        return {"time": np.asarray(times), "jpeg": [p.read_bytes() for p in files],
                "backend": info, "camera": camera, "width": width, "height": height}


def render_video(flight: Mapping, out, *, airframe: Airframe | None = None, task_name: str = "",
                 title: str = "", fps: float = 25.0, width: int = 480, height: int = 360,
                 camera: str = "chase", timeout: float = 600) -> Path | None:
    """Render ``flight`` to ``out``: an ``.mp4``, or an ``.rrd`` recording with camera frames.

    Returns the path written, or None (logging and printing why) where no OpenGL backend works,
    where an mp4 is asked for and imageio/imageio-ffmpeg are not installed, or where rendering
    fails. Never raises for a missing GL stack; raises ValueError for another suffix.
    """
    out = Path(out)
    if out.suffix not in (".mp4", ".rrd"):
        raise ValueError(f"video output {str(out)!r} must end in .mp4 or .rrd")
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix == ".mp4":
        if not mp4_writer_available():
            note = ("no mp4 writer (pip install imageio imageio-ffmpeg); render to a .rrd to keep "
                    "the frames in a Rerun recording instead")
            log.info("quad_mj: video skipped: %s", note)
            print(f"quad_mj.viz.video: skipped: {note}", file=sys.stderr)
            return None
        ok, info = _run_worker(flight, out, "mp4", airframe=airframe, fps=fps, width=width,
                               height=height, camera=camera, quality=85, timeout=timeout)
        if not ok:
            log.info("quad_mj: video skipped: %s", info)
            print(f"quad_mj.viz.video: skipped: {info}", file=sys.stderr)
            return None
        times = out.parent / (out.name + ".times.json")
        times.unlink(missing_ok=True)
        return out
    frames = render_frames(flight, airframe=airframe, fps=fps, width=width, height=height,
                           camera=camera, timeout=timeout)
    if frames is None:
        return None

    return record_flight(out, dict(flight), task_name=task_name, title=title, airframe=airframe,
                         video=frames)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--worker":
        sys.exit(_worker(sys.argv[2]))
    print("usage: python -m quad_mj.viz.video --worker JOB.json (internal)", file=sys.stderr)
    sys.exit(2)
