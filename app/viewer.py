"""The 3D view (viser): the arm, the tool tip, the target and the traced paths, in inches.

Fed from the loop's snapshots by its own thread at 30 Hz, never from inside the control tick.
It only shows: nothing in it moves the arm. Drawn from the FK of every joint origin
(sim.kinematics.joint_origins of the encoder angles, with the parameters the controller uses):
base plate, joint-1 post and links as line segments, joints as spheres, the tool tip, the
target, the latest tracker point, and the FK and tracker paths in two colours, each kept to
VIEW_PATH_POINTS points. Updates go through viser's handles inside server.atomic(); a frame
whose snapshot has not changed sends nothing.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import viser

from sim.kinematics import joint_origins

from .live import LiveLoop

FRAME_HZ = 30.0
PATH_HZ = 5.0  # the paths are the heavy part; they are re-sent at most this often
VIEW_PATH_POINTS = 2000

LINK_COLOR = (60, 60, 70)
JOINT_COLOR = (230, 160, 30)
TIP_COLOR = (220, 40, 40)
TARGET_COLOR = (40, 180, 60)
FK_PATH_COLOR = (40, 110, 230)
TRACKER_PATH_COLOR = (240, 120, 20)


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """(N, 3) points -> (N-1, 2, 3) segments joining neighbours; at least one (degenerate) segment."""
    if len(points) < 2:
        p = points[0] if len(points) else np.zeros(3)
        return np.stack([p, p])[None, :, :]
    return np.stack([points[:-1], points[1:]], axis=1)


class ArmViewer:
    """A viser server and the thread that keeps its scene in step with the loop's snapshots."""

    def __init__(self, loop: LiveLoop, host: str = "127.0.0.1", port: int = 8080):
        self.loop = loop
        self.host = host
        self.requested_port = port
        self.server: viser.ViserServer | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.frames_sent = 0

    @property
    def port(self) -> int | None:
        return self.server.get_port() if self.server is not None else None

    def start(self) -> None:
        self.server = viser.ViserServer(host=self.host, port=self.requested_port, verbose=False)
        self._build_scene(self.server)
        self._thread = threading.Thread(target=self._run, name="wingbox-viewer", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        if self.server is not None:
            self.server.stop()
            self.server = None

    # -- scene ------------------------------------------------------------------------------------
    def _build_scene(self, server: viser.ViserServer) -> None:
        scene = server.scene
        scene.set_up_direction("+z")
        # Frame the whole arm (20 in of reach, inches as scene units) from above and in front,
        # rather than viser's default close-up of the origin; the panel folds away.
        server.initial_camera.position = (10.0, -19.0, 14.0)
        server.initial_camera.look_at = (10.0, 0.0, 1.0)
        server.gui.configure_theme(control_layout="collapsible", control_width="small")
        scene.add_grid("/grid", width=48.0, height=48.0, cell_size=1.0, section_size=6.0, position=(0, 0, -0.51))
        scene.add_box("/base_plate", color=(190, 190, 195), dimensions=(44.0, 44.0, 0.5), position=(0.0, 0.0, -0.25))
        snap = self.loop.snapshot
        pts = joint_origins(snap.params, snap.joints_rad)
        self.links = scene.add_line_segments("/arm/links", np.stack([pts[:-1], pts[1:]], axis=1), LINK_COLOR,
                                             thickness=0.35)
        self.joints = [scene.add_icosphere(f"/arm/joint{j}", radius=0.45, color=JOINT_COLOR, position=pts[j])
                       for j in range(1, 5)]
        self.tip = scene.add_icosphere("/arm/tool_tip", radius=0.22, color=TIP_COLOR, position=pts[5])
        self.target = scene.add_icosphere("/target", radius=0.3, color=TARGET_COLOR, wireframe=True,
                                          visible=False)
        self.tracker_point = scene.add_icosphere("/tracker_point", radius=0.12, color=TRACKER_PATH_COLOR,
                                                 visible=False)
        empty = polyline_segments(np.zeros((0, 3)))
        self.fk_path = scene.add_line_segments("/path/fk", empty, FK_PATH_COLOR, thickness=0.06, visible=False)
        self.tracker_path = scene.add_line_segments("/path/tracker", empty, TRACKER_PATH_COLOR, thickness=0.06,
                                                    visible=False)

    def _run(self) -> None:
        period = 1.0 / FRAME_HZ
        last_tick = -1
        path_version = -1
        next_path = 0.0
        next_frame = time.monotonic()
        while not self._stop.is_set():
            snap = self.loop.snapshot
            now = time.monotonic()
            if snap.tick != last_tick and self.server is not None:
                last_tick = snap.tick
                send_paths = snap.path_version != path_version and now >= next_path
                if send_paths:
                    path_version, next_path = snap.path_version, now + 1.0 / PATH_HZ
                try:
                    self._update(snap, send_paths)
                    self.frames_sent += 1
                except Exception:  # noqa: BLE001 -- a view glitch must not end the view
                    pass
            next_frame += period
            delay = next_frame - time.monotonic()
            if delay < -period:
                next_frame = time.monotonic()
            self._stop.wait(max(delay, 0.0))

    def _update(self, snap, send_paths: bool) -> None:
        pts = joint_origins(snap.params, snap.joints_rad)
        with self.server.atomic():
            self.links.points = np.stack([pts[:-1], pts[1:]], axis=1)
            for j, handle in enumerate(self.joints, start=1):
                handle.position = pts[j]
            self.tip.position = pts[5]
            if snap.target_in is not None:
                self.target.position = snap.target_in
            self.target.visible = snap.target_in is not None
            if snap.tool_tracker_in is not None:
                self.tracker_point.position = snap.tool_tracker_in
            self.tracker_point.visible = snap.tool_tracker_in is not None
            if send_paths:
                for handle, ring in ((self.fk_path, self.loop.fk_path), (self.tracker_path, self.loop.tracker_path)):
                    xyz = ring.read(VIEW_PATH_POINTS)[:, 1:]
                    handle.points = polyline_segments(xyz)
                    handle.visible = len(xyz) >= 2
