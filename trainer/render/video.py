"""Render a replay (a sequence of generalised positions) offscreen to a WebM clip that browsers play.

OpenCV's wheels have no H.264 encoder, and mp4v (MPEG-4 part 2) does not play in browsers; VP8 and VP9 in WebM
do. Clips are VP8, VP9 the fallback: OpenCV's writer offers no encoder speed setting, and at its defaults VP9
is much slower than VP8 at the same quality, time that annotators wait for after every policy. Shadows are off:
on a software (llvmpipe) renderer they cost most of the frame rate (docs/benchmarks.md, evidence behind the
code's defaults).
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import cv2
import mujoco
import numpy as np

from trainer.sim.env import MODEL_PATH

CODECS = ("VP80", "VP90")


@contextlib.contextmanager
def _stderr_silenced():
    """OpenCV's FFmpeg backend prints "tag 'VP80' is not supported with codec id 139" on every VP8 writer it
    opens (and then writes VP8 all the same; VP9 likewise), straight to file descriptor 2; a worker would print it
    for every clip."""
    sys.stderr.flush()
    saved = os.dup(2)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def _writer(path: Path, fps: float, size: tuple[int, int]) -> cv2.VideoWriter:
    for codec in CODECS:
        with _stderr_silenced():
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), fps, size)
        if writer.isOpened():
            return writer
        writer.release()
    raise RuntimeError(f"OpenCV cannot write WebM with any of {CODECS}")


def render_clip(
    qpos: np.ndarray,
    path: Path | str,
    step_dt: float = 0.02,
    fps: int = 30,
    width: int = 640,
    height: int = 360,
    model_path: Path | str = MODEL_PATH,
) -> Path:
    """Write the replay ``qpos`` (T, nq), sampled every ``step_dt`` s, to ``path`` as WebM; returns the path.

    The camera looks at the trunk from its left-front side and follows it, smoothed, so that gait and posture stay
    in view while the robot walks away from its start.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = mujoco.MjModel.from_xml_path(str(model_path))
    data = mujoco.MjData(model)
    duration = len(qpos) * step_dt
    n_frames = max(1, round(duration * fps))
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.azimuth, camera.elevation = 2.0, 120.0, -14.0
    option = mujoco.MjvOption()
    lookat = np.array(qpos[0, :3], dtype=float)
    writer = _writer(path, fps, (width, height))
    try:
        with mujoco.Renderer(model, height, width) as renderer:
            for k in range(n_frames):
                t = min(round(k / fps / step_dt), len(qpos) - 1)
                data.qpos[:] = qpos[t]
                mujoco.mj_forward(model, data)
                lookat += 0.3 * (np.array([data.qpos[0], data.qpos[1], 0.35]) - lookat)
                camera.lookat[:] = lookat
                renderer.update_scene(data, camera=camera, scene_option=option)
                frame = renderer.render()
                writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    return path
