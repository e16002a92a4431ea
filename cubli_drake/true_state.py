"""The plant's true state on the ports an estimator provides, so that every controller can
also run on the truth (for analysis, and to separate estimation from control errors)."""

import numpy as np
from pydrake.systems.framework import LeafSystem

from .plant import CubePlant


class TrueState(LeafSystem):
    """Input ``plant_state`` ([q; v] of the plant).  Outputs, like an estimator's:
    ``quaternion`` (4, [w, x, y, z] of R_WB), ``angular_velocity`` (3, body frame),
    ``wheel_angle`` and ``wheel_speed`` (n, relative to the body)."""

    def __init__(self, cube: CubePlant):
        super().__init__()
        plant = cube.plant
        self._plant = plant
        self._body = cube.body
        self._scratch = plant.CreateDefaultContext()
        self._last = None
        nq, nv = plant.num_positions(), plant.num_velocities()
        self._wq = [j.position_start() for j in cube.wheel_joints]
        self._wv = [nq + j.velocity_start() for j in cube.wheel_joints]
        self._state = self.DeclareVectorInputPort("plant_state", nq + nv)
        n = len(cube.wheel_joints)
        self.DeclareVectorOutputPort("quaternion", 4, self._quaternion)
        self.DeclareVectorOutputPort("angular_velocity", 3, self._angular_velocity)
        self.DeclareVectorOutputPort("wheel_angle", n, lambda c, o: o.SetFromVector(self._state.Eval(c)[self._wq]))
        self.DeclareVectorOutputPort("wheel_speed", n, lambda c, o: o.SetFromVector(self._state.Eval(c)[self._wv]))

    def _set(self, context):
        # Both outputs are read at the same tick: set the scratch state (which discards
        # its cached kinematics) only when it changed.
        x = self._state.Eval(context)
        if self._last is None or not np.array_equal(x, self._last):
            self._plant.SetPositionsAndVelocities(self._scratch, x)
            self._last = np.array(x)

    def _quaternion(self, context, out):
        self._set(context)
        q = self._plant.EvalBodyPoseInWorld(self._scratch, self._body).rotation().ToQuaternion()
        out.SetFromVector(q.wxyz())

    def _angular_velocity(self, context, out):
        self._set(context)
        R = self._plant.EvalBodyPoseInWorld(self._scratch, self._body).rotation()
        w_W = self._plant.EvalBodySpatialVelocityInWorld(self._scratch, self._body).rotational()
        out.SetFromVector(R.inverse().multiply(np.asarray(w_W)))
