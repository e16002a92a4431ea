"""Meshcat: a localhost server, the recording as HTML, and what Meshcat shows beyond the
plant.

``start_meshcat`` binds to localhost (Drake's own default binds every interface).
``MeshcatExtras`` adds the estimated attitude as a ghost, a trail of the
centre of mass, and the brake's state.  Also written into a Meshcat recording, so the
HTML export carries them.

``MeshcatExtras`` publishes at ``rate`` (30 Hz): the ghost is a translucent cube at the
estimate's orientation (placed at the body's true position: the estimators have no
position), the trail a line through the last centre-of-mass positions, the brake a small
block at the pad that turns red while it is engaged.
"""

from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.common.eigen_geometry import Quaternion
from pydrake.systems.framework import LeafSystem

GHOST_PATH = "/cubli/ghost"
TRAIL_PATH = "/cubli/trail"
BRAKE_PATH = "/cubli/brake"


def start_meshcat(host: str = "localhost", port=None):
    """Drake's Meshcat bound to ``host`` (Drake's own default binds every interface)."""
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    params.host = host
    if port:
        params.port = port
    meshcat = Meshcat(params)
    frame_the_cube(meshcat)
    return meshcat


def frame_the_cube(meshcat) -> None:
    """Put the camera half a metre from the pivot, looking at a 15 cm cube."""
    meshcat.SetCameraPose(np.array([0.45, -0.55, 0.32]), np.array([0.0, 0.04, 0.08]))


def write_recording(meshcat, path: Path) -> Path:
    """The published animation as one self-contained HTML file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(meshcat.StaticHtml())
    return path


class MeshcatExtras(LeafSystem):
    def __init__(self, meshcat, cube, rate: float = 30.0, trail_length: int = 300,
                 with_estimate: bool = False, with_brake: bool = False):
        super().__init__()
        self._meshcat = meshcat
        self._cube = cube
        plant = cube.plant
        self._plant = plant
        self._scratch = plant.CreateDefaultContext()
        nx = plant.num_positions() + plant.num_velocities()
        self._state = self.DeclareVectorInputPort("plant_state", nx)
        self._q_est = self.DeclareVectorInputPort("estimated_quaternion", 4) if with_estimate else None
        nb = len(cube.robot.brakes)
        self._brake = self.DeclareVectorInputPort("brake_engaged", nb) if with_brake else None
        self._trail = []
        self._trail_length = trail_length
        s = cube.robot.cube_side
        self._center = np.full(3, s / 2)
        if with_estimate:
            meshcat.SetObject(GHOST_PATH, Box(s, s, s), Rgba(0.2, 0.5, 1.0, 0.25))
        if with_brake:
            meshcat.SetObject(BRAKE_PATH, Box(0.01, 0.02, 0.02), Rgba(0.3, 0.3, 0.3, 1.0))
            pad = cube.robot.brakes[0].pad_frame
            self._pad = plant.GetFrameByName(pad, cube.model)
        self.DeclarePeriodicPublishEvent(1.0 / rate, 0.0, self._publish)

    def clear_trail(self) -> None:
        """Forget the trail (a run restarted from its initial state)."""
        self._trail = []
        self._meshcat.Delete(TRAIL_PATH)

    def _record(self, t, path, X=None, color=None):
        """Set it live, and also into the recording when one is running."""
        m = self._meshcat
        if X is not None:
            m.SetTransform(path, X)
        if color is not None:
            m.SetProperty(path, "color", color)
        try:
            anim = m.get_mutable_recording()
        except Exception:  # no recording
            return
        frame = anim.frame(t)
        if X is not None:
            anim.SetTransform(frame, path, X)
        if color is not None:
            anim.SetProperty(frame, path, "color", color)

    def _publish(self, context):
        t = context.get_time()
        plant, cube = self._plant, self._cube
        plant.SetPositionsAndVelocities(self._scratch, self._state.Eval(context))
        X_WB = plant.EvalBodyPoseInWorld(self._scratch, cube.body)
        com = plant.CalcCenterOfMassPositionInWorld(self._scratch, [cube.model])
        self._trail.append(np.asarray(com))
        self._trail = self._trail[-self._trail_length:]
        if len(self._trail) >= 2:
            self._meshcat.SetLine(TRAIL_PATH, np.array(self._trail).T, 2.0, Rgba(1.0, 0.6, 0.0, 1.0))
        if self._q_est is not None:
            q = self._q_est.Eval(context)
            if np.all(np.isfinite(q)) and np.linalg.norm(q) > 0:
                R = RotationMatrix(Quaternion(q / np.linalg.norm(q)))
                # the ghost turns about the body's true centre: only the attitude is estimated
                p_center = X_WB.multiply(self._center)
                X = RigidTransform(R, p_center)
                self._record(t, GHOST_PATH, X=X)
        if self._brake is not None:
            on = bool(self._brake.Eval(context)[0] > 0.5)
            X_pad = self._pad.CalcPoseInWorld(self._scratch)
            self._record(t, BRAKE_PATH, X=X_pad,
                         color=[0.9, 0.1, 0.1, 1.0] if on else [0.3, 0.3, 0.3, 1.0])
