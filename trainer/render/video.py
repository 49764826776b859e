"""Render a replay (a sequence of generalised positions) offscreen to a WebM clip that browsers play.

OpenCV's wheels have no H.264 encoder, and mp4v (MPEG-4 part 2) does not play in browsers; VP9 and VP8 in WebM
do, so clips are written as VP9 with VP8 as the fallback. Shadows are off: on a software (llvmpipe) renderer
they cost about ten times the frame rate.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np

from trainer.sim.env import MODEL_PATH

CODECS = ("VP90", "VP80")


_working_codec: list[str] = []
"""The first codec of CODECS that this OpenCV build writes, found once per process."""


def _writer(path: Path, fps: float, size: tuple[int, int]) -> cv2.VideoWriter:
    for codec in _working_codec or CODECS:
        level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)  # a failed probe warns on every clip
        try:
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), fps, size)
        finally:
            cv2.utils.logging.setLogLevel(level)
        if writer.isOpened():
            _working_codec[:] = [codec]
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
