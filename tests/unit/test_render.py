"""A rendered clip is a real WebM that OpenCV reads back with the expected frames."""

from __future__ import annotations

import cv2
import numpy as np

from trainer.render import render_clip
from trainer.sim.env import QuadrupedEnv


def test_clip_is_valid_webm_that_reads_back(tmp_path):
    with QuadrupedEnv(1, episode_length=200, seed=0) as env:
        qpos = []
        for _ in range(50):  # 1 s
            env.step(np.zeros((1, env.num_actions)))
            qpos.append(env.last_qpos[0].copy())
    path = render_clip(np.array(qpos), tmp_path / "clip.webm", width=320, height=180)
    head = path.read_bytes()[:64]
    assert head[:4] == b"\x1a\x45\xdf\xa3"  # EBML magic: Matroska/WebM
    assert b"webm" in head
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    assert len(frames) == 30  # 1 s at 30 fps
    assert frames[0].shape == (180, 320, 3)
    assert np.std(frames[0]) > 5  # a scene, not a blank frame
