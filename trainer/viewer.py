"""`dapper view`: an interactive 3D replay, in the browser (viser), of one episode of a policy of the database.

It replays the generalised positions stored beside the policy's checkpoint (the same ones its clips were
rendered from), so what one sees is exactly what an annotator compared, from any angle and at any speed. Poses
come from ``mj_kinematics`` on the sim's own MJCF model, drawn with viser's primitives, so the viewer needs no
meshes and no GPU.
"""

from __future__ import annotations

import contextlib
import io
import signal
import socket
import threading
import time
from dataclasses import dataclass

import mujoco
import numpy as np
import viser

from trainer.sim.env import MODEL_PATH
from trainer.store.lookup import find_policy
from trainer.store.settings import Settings

STEP_DT = 0.02
"""Seconds between two stored positions: the 50 Hz policy rate (4 physics steps of 5 ms), as clips use it."""
SPEEDS = {"0.25×": 0.25, "0.5×": 0.5, "1×": 1.0, "2×": 2.0}
DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)
"""MuJoCo's default geom rgba: a geom that kept it takes its material's colour."""


@dataclass
class Replay:
    """One episode to show, with what the info line tells about its policy."""

    qpos: np.ndarray
    """(T, nq) float64 generalised positions, one per policy step, cut at the episode's end."""
    experiment_id: int
    experiment_name: str
    key: str
    kind: str
    iteration: int
    episode: int
    episodes: int
    features: dict[str, float]
    d_pref: float | None
    source: str

    def describe(self) -> str:
        """Markdown for the GUI panel."""
        name = f" ({self.experiment_name})" if self.experiment_name else ""
        feats = ", ".join(f"{k} {v:.3g}" for k, v in self.features.items()) or "none recorded"
        d_pref = "" if self.d_pref is None else f" · d_pref {self.d_pref:.3f}"
        return (
            f"**Experiment {self.experiment_id}**{name}  \n"
            f"policy **{self.key}** ({self.kind}, iteration {self.iteration}){d_pref}  \n"
            f"episode {self.episode} of {self.episodes}, {len(self.qpos)} frames ({len(self.qpos) * STEP_DT:.2f} s)"
            f"  \nfeatures: {feats}  \n_{self.source}_"
        )


def load_replay(settings: Settings, experiment_id: int, policy_id: int, episode: int = 0) -> Replay:
    """The episode of ``policy_id`` (the ``PolicyRow.id`` the REST API lists); ValueError for bad ids."""
    record = find_policy(settings, experiment_id, policy_id)
    info = {
        "experiment_name": record.experiment_name,
        "key": record.key,
        "kind": record.kind,
        "iteration": record.iteration,
        "features": record.features,
        "d_pref": record.d_pref,
    }
    bank = record.checkpoint.with_suffix(".npz")
    if not bank.is_file():
        raise ValueError(f"policy {info['key']} has no stored trajectory ({bank} is missing)")
    with np.load(bank) as data:
        qpos_all, lengths = data["qpos"], data["length"]
    source = f"stored trajectory bank {bank.name}"
    if not 0 <= episode < len(qpos_all):
        raise ValueError(f"--episode must be in 0..{len(qpos_all) - 1} for policy {info['key']}, got {episode}")
    qpos = qpos_all[episode, : max(1, int(lengths[episode]))].astype(np.float64)
    return Replay(qpos, experiment_id, episode=episode, episodes=len(qpos_all), source=source, **info)


def _colour(model: mujoco.MjModel, g: int) -> tuple[tuple[int, int, int], float | None]:
    """RGB 0..255 and opacity (None when opaque) as MuJoCo shows the geom: its rgba, else its material's."""
    rgba = model.geom_rgba[g]
    if model.geom_matid[g] >= 0 and np.allclose(rgba, DEFAULT_RGBA):
        rgba = model.mat_rgba[model.geom_matid[g]]
    rgb = tuple(round(255 * float(c)) for c in rgba[:3])
    return (rgb[0], rgb[1], rgb[2]), (float(rgba[3]) if rgba[3] < 1.0 else None)


def _add_geom(scene: viser.SceneApi, name: str, model: mujoco.MjModel, g: int) -> viser.SceneNodeHandle:
    """One viser node for geom ``g`` at its pose in its body's frame; a capsule is a frame of three parts."""
    kind, size = mujoco.mjtGeom(int(model.geom_type[g])), model.geom_size[g]
    color, opacity = _colour(model, g)
    position, wxyz = tuple(float(v) for v in model.geom_pos[g]), tuple(float(v) for v in model.geom_quat[g])
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        dims = tuple(2 * float(v) for v in size)
        return scene.add_box(name, color, dims, opacity=opacity, position=position, wxyz=wxyz)
    if kind in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
        scale = tuple(float(v) for v in size) if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID else 1.0
        radius = 1.0 if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID else float(size[0])
        return scene.add_icosphere(name, radius, color, scale=scale, opacity=opacity, position=position, wxyz=wxyz)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:  # viser's cylinders, like MuJoCo's, run along local z
        return scene.add_cylinder(
            name, float(size[0]), 2 * float(size[1]), color, opacity=opacity, position=position, wxyz=wxyz
        )
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:  # viser has no capsule: a cylinder capped by two spheres
        frame = scene.add_frame(name, show_axes=False, position=position, wxyz=wxyz)
        radius, half = float(size[0]), float(size[1])
        scene.add_cylinder(f"{name}/shaft", radius, 2 * half, color, opacity=opacity)
        for end, z in (("top", half), ("bottom", -half)):
            scene.add_icosphere(f"{name}/{end}", radius, color, opacity=opacity, position=(0.0, 0.0, z))
        return frame
    raise ValueError(f"geom {g} of the model is a {kind.name}, which the viewer cannot draw")


class RobotScene:
    """The robot as viser nodes: a frame per body posed from ``mj_kinematics``, its geoms fixed under it."""

    def __init__(self, server: viser.ViserServer, model: mujoco.MjModel) -> None:
        self.server, self.model = server, model
        self.data = mujoco.MjData(model)
        self.bodies: dict[int, viser.FrameHandle] = {}
        self.geoms: list[viser.SceneNodeHandle] = []
        """One node per drawn geom: every geom of every body but the world's (the floor is the grid)."""
        self._lock = threading.Lock()
        """Playback and a dragged slider both pose the robot, from different threads, through one MjData."""
        for g in range(model.ngeom):
            b = int(model.geom_bodyid[g])
            if b == 0 or model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                continue
            body = model.body(b).name or f"body{b}"
            if b not in self.bodies:
                self.bodies[b] = server.scene.add_frame(f"/robot/{body}", show_axes=False)
            self.geoms.append(_add_geom(server.scene, f"/robot/{body}/{model.geom(g).name or f'geom{g}'}", model, g))

    def frame(self, name: str) -> viser.FrameHandle:
        return self.bodies[self.model.body(name).id]

    def show(self, qpos: np.ndarray) -> None:
        """Pose every body frame for ``qpos``; clients apply the update at once, so no half-moved robot."""
        with self._lock, self.server.atomic():
            self.data.qpos[:] = qpos
            mujoco.mj_kinematics(self.model, self.data)
            for b, node in self.bodies.items():
                node.position = self.data.xpos[b].copy()
                node.wxyz = self.data.xquat[b].copy()


def _check_host(host: str) -> None:
    """viser waits forever for a server that cannot bind (it only tries the next ports): fail first, clearly."""
    try:
        with socket.create_server((host, 0), family=socket.AF_INET6 if ":" in host else socket.AF_INET):
            pass
    except OSError as err:
        raise ValueError(f"cannot listen on --host {host}: {err.strerror or err}") from None


def serve(replay: Replay, host: str = "127.0.0.1", port: int = 8080) -> None:
    """Serve the replay until Ctrl-C: ground grid, robot, play/pause, timeline, speed, info; playback loops."""
    _check_host(host)
    with contextlib.redirect_stdout(io.StringIO()):  # viser's banner box, even with verbose=False: one line is ours
        server = viser.ViserServer(host=host, port=port, label="dapper view", verbose=False)
    try:
        server.scene.add_grid("/ground", width=20.0, height=20.0, cell_size=0.5)
        robot = RobotScene(server, mujoco.MjModel.from_xml_path(str(MODEL_PATH)))
        qpos, n = replay.qpos, len(replay.qpos)
        start = qpos[0, :3]
        server.initial_camera.look_at = (float(start[0]), float(start[1]), 0.3)
        server.initial_camera.position = (float(start[0]) + 1.5, float(start[1]) - 2.5, 1.3)
        server.gui.add_markdown(replay.describe())
        playing = server.gui.add_checkbox("Play", True, hint="pause to step through with the timeline")
        timeline = server.gui.add_slider("Frame", min=0, max=n - 1, step=1, initial_value=0)
        speed = server.gui.add_dropdown("Speed", list(SPEEDS), initial_value="1×")
        timeline.on_update(lambda _event: robot.show(qpos[min(int(timeline.value), n - 1)]))
        robot.show(qpos[0])
        # viser moves on to the next free port when the one asked for is taken, and binds a free one for 0.
        print(f"dapper view: http://{host}:{server.get_port()} (policy {replay.key}, {n} frames)", flush=True)
        # Ctrl-C (or a TERM) ends the loop through a flag: a KeyboardInterrupt raised inside viser's own calls
        # could leave one of its locks taken, and then stopping the server hangs (seen under load in CI).
        leave = threading.Event()
        previous = {sig: signal.signal(sig, lambda *_: leave.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            deadline = time.monotonic()
            while not leave.is_set():
                # After a stall, go on from now rather than racing through the missed frames.
                deadline = max(deadline + STEP_DT / SPEEDS[speed.value], time.monotonic() - STEP_DT)
                if leave.wait(max(0.0, deadline - time.monotonic())):
                    break
                if playing.value and n > 1:
                    timeline.value = (int(timeline.value) + 1) % n  # its callback poses the robot
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    except KeyboardInterrupt:
        pass  # Ctrl-C while the scene is being built: leaving is not an error
    finally:
        with contextlib.redirect_stdout(io.StringIO()):  # and its "Server stopped"
            server.stop()


def view(experiment_id: int, policy_id: int, episode: int = 0, host: str = "127.0.0.1", port: int = 8080) -> None:
    """The `dapper view` command: the database and media folder come from the ``DAPPER_*`` settings."""
    if not 0 <= port <= 65535:
        raise ValueError(f"--port must be in 0..65535, got {port}")
    serve(load_replay(Settings(), experiment_id, policy_id, episode), host, port)
