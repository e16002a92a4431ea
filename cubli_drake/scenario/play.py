"""``cubli-drake play``: a scenario live in Meshcat, to push, retune and reset.

``PlaySession(scenario, meshcat)`` builds the scenario's diagram with ``interactive=True``
(``cubli_drake.scenario.builder``), which exports three inputs, and adds Meshcat controls
that drive them, polled between simulator steps:

- **Push** (key Space): a disturbance impulse ``push impulse`` [mN m s] on the body,
  through the station's ``disturbance_torque`` input (the same map onto the plant's
  generalized forces as a scenario's ``disturbances:`` windows), as a constant torque
  for ``PUSH_DURATION`` (the windows' default 10 ms).  Its ``push direction`` [deg] is
  the horizontal direction the cube's top is pushed, from world +x: the torque axis is
  e_z x d.  On the hinge only the component along the axle (world x) acts.
- **Reset** (key R): the scenario's initial context again, time 0, Drake's Initialize.
- **Stop** (key Escape): ends the loop.
- **Jump** (key J; jump scenarios): the jump supervisor's ``go`` input; the supervisor
  leaves LYING by its own rule (lying, after its ``start``) only once it is set.
- Gain sliders: the controller's design values, written into a copy of the scenario's
  controller config, turned into the law by the factory (``scenario_controller``, the
  one path every run takes) and fed as its ``gains`` vector into the tunable law's
  ``gains`` input: PID, the six gains; LQR, the Bryson weights (the design is redone);
  feedback linearization and Euler PD, eq. (134)'s omega_n, zeta and alpha (paper 003).
- Readouts: sliders the loop sets every frame for the tilt from the target equilibrium
  and each wheel's speed; a button whose label names the jump supervisor's mode (else
  ``balancing`` or ``fallen``, the controller's fall latch), relabelled when it changes
  (Meshcat has no text element).

``run(duration, realtime)`` advances ``FRAME`` seconds at a time with
``Simulator.set_target_realtime_rate(1)`` (``realtime=False``: as fast as it goes, for
tests), until Stop, ``duration`` simulated seconds played or Ctrl-C.
"""

import copy
import dataclasses
import math
import sys
from dataclasses import dataclass
from typing import Dict, List, Optional

import numpy as np

from ..control import config as kinds
from ..laws.chain import CHAIN_MODE_NAMES as MODE_NAMES
from ..laws.supervisor import LYING
from ..model import physics
from ..model.plant import equilibrium_pose, mass_properties
from ..model.reduced import CubeModel
from .builder import ScenarioDiagram, build, scenario_controller
from .schema import Scenario, ScenarioError

RPM = 60.0 / (2 * math.pi)
FRAME = 1.0 / 30.0  # s between polls of the controls (and readout updates)
PUSH_DURATION = 0.01  # s; a disturbance window's default duration (station.Disturbance)
DEFAULT_KICK = 1.0  # rad/s: the default push changes the tilt rate by about this much

PUSH, RESET, STOP, JUMP = "Push", "Reset", "Stop", "Jump"
PUSH_IMPULSE, PUSH_DIRECTION = "push impulse [mN m s]", "push direction [deg]"
TILT = "readout: tilt [deg]"


def wheel_readout(i: int) -> str:
    return f"readout: wheel {i} [rpm]"


def mode_readout(mode: str) -> str:
    """The label of the mode's readout (a button that only shows text)."""
    return f"readout: mode {mode}"


@dataclass(frozen=True)
class Knob:
    """A slider on one field of the controller config (``path``, dotted), shown as
    ``value / scale`` (``scale`` converts the display unit to SI)."""

    label: str
    path: str
    low: float
    high: float
    step: float
    scale: float = 1.0


def _get(obj, path: str):
    for name in path.split("."):
        obj = getattr(obj, name)
    return obj


def _set(obj, path: str, value) -> None:
    *head, last = path.split(".")
    for name in head:
        obj = getattr(obj, name)
    setattr(obj, last, value)


def _span(value: float, step_fraction: float = 0.01):
    """A slider range around a positive ``value``: 0 .. 3 value, steps of 1 % of it."""
    value = abs(value) or 1.0
    return 0.0, 3.0 * value, value * step_fraction


def controller_knobs(c, spec) -> List[Knob]:
    """The sliders of a controller config ``c`` (module docstring)."""
    if isinstance(c, kinds.Pid):
        knobs = []
        for loop in ("angle", "wheel"):
            for term in ("kp", "ki", "kd"):
                v = _get(c, f"gains.{loop}.{term}")
                if v != 0.0:  # a term the design leaves out stays out
                    knobs.append(Knob(f"PID {loop} {term}", f"gains.{loop}.{term}", *_span(v)))
        return knobs
    if isinstance(c, kinds.Lqr):
        w = c.weights
        deg, rpm = math.radians(1.0), 1.0 / RPM
        return [
            Knob("LQR max tilt [deg]", "weights.max_tilt", 0.1, 6 * math.degrees(w.max_tilt), 0.1, deg),
            Knob("LQR max rate [rad/s]", "weights.max_rate", 0.05, 6 * w.max_rate, 0.05),
            Knob("LQR max wheel speed [rpm]", "weights.max_wheel_speed", 10.0,
                 6 * w.max_wheel_speed * RPM, 10.0, rpm),
        ]
    if isinstance(c, kinds.FeedbackLinearization):  # and EulerPd
        name = "FL" if type(c) is kinds.FeedbackLinearization else "Euler PD"
        return [
            Knob(f"{name} omega_n [rad/s]", "omega_n", 0.5, 30.0, 0.05),
            Knob(f"{name} zeta", "zeta", 0.1, 2.0, 0.01),
            Knob(f"{name} alpha", "alpha", 0.0, 1.0, 0.01),
        ]
    return []


class PlaySession:
    """A scenario running live in ``meshcat`` with push, reset, stop (and jump) buttons,
    gain sliders and readouts (module docstring)."""

    def __init__(self, s: Scenario, meshcat):
        if isinstance(s.controller, kinds.NoController):
            where = s.source or s.name or "scenario"
            raise ScenarioError(f"{where}: controller: !NoController: nothing to play with "
                                "(play needs a balancing controller)")
        self.scenario = s
        self.meshcat = meshcat
        self.sd: ScenarioDiagram = build(s, meshcat, interactive=True)
        sd, cube = self.sd, self.sd.cube
        self.diagram = sd.diagram
        self.simulator = sd.simulator(initialize=False)
        self.context = self.simulator.get_mutable_context()
        self._initial = self.context.Clone()  # before Initialize: what Reset restores
        self._plant_context = cube.plant.GetMyContextFromRoot(self.context)
        self._up0 = (equilibrium_pose(cube, s.target_equilibrium()).rotation().matrix().T
                     @ [0.0, 0.0, 1.0])
        nq = cube.plant.num_positions()
        self._wheel_v = [nq + j.velocity_start() for j in cube.wheel_joints]
        self._has_jump = sd.supervisor is not None
        # the supervisor's mode: the jump's, or the whole jump-up's (its modes extend the jump's)
        self._mode_port = (sd.ports.get(f"{sd.supervisor.name}.mode")
                           if sd.supervisor is not None else None)
        self._fallen_port = sd.ports[f"{sd.controller.name}.fallen"]
        self.push_count = 0
        self.stopped = False
        self.played = 0.0  # simulated seconds played (resets included)
        self._push_end: Optional[float] = None  # the end of a push's window, during one
        self._push_torque = np.zeros(3)
        self._frame_start: Optional[float] = None  # the time a step started, during one
        self._go = 0.0
        self._add_controls()
        self._fix_inputs()
        self.simulator.Initialize()
        self.update_readout()

    # -------------------------------------------------------------- the controls
    def _add_controls(self) -> None:
        m, spec = self.meshcat, self.sd.spec
        self._clicks: Dict[str, int] = {}
        buttons = [(PUSH, "Space"), (RESET, "KeyR"), (STOP, "Escape")]
        if self._has_jump:
            buttons.append((JUMP, "KeyJ"))
        for name, key in buttons:
            m.AddButton(name, key)
            self._clicks[name] = 0
        # the push: about DEFAULT_KICK rad/s on the pivot's smallest moment of inertia
        inertia = float(np.min(np.linalg.eigvalsh(mass_properties(spec).I_O)))
        j0 = 1e3 * inertia * DEFAULT_KICK
        self.push_impulse_default = m.AddSlider(PUSH_IMPULSE, 0.0, 4 * j0, j0 / 100, j0)
        m.AddSlider(PUSH_DIRECTION, -180.0, 180.0, 5.0, 90.0)
        self.knobs = controller_knobs(self.scenario.controller, spec)
        self._config = copy.deepcopy(self.scenario.controller)
        if isinstance(self._config, kinds.FeedbackLinearization) and not self._config.omega_n:
            self._config.omega_n = CubeModel.from_robot(spec).corner_pole  # what 0 means
        self._knob_values = {}  # the sliders' values at the last poll
        for k in self.knobs:
            v = m.AddSlider(k.label, k.low, k.high, k.step, _get(self._config, k.path) / k.scale)
            self._knob_values[k.label] = v
        # Where a slider's rounding put the config's value: a knob still there keeps the
        # config's exact value.
        self._knob_start = dict(self._knob_values)
        self.gains = np.asarray(self.sd.controller.gain_vector(), float)
        m.AddSlider(TILT, 0.0, 180.0, 0.01, 0.0)
        for i in range(len(self.sd.cube.wheel_joints)):
            m.AddSlider(wheel_readout(i), -10000.0, 10000.0, 1.0, 0.0)
        self._mode_label = None

    def _fix_inputs(self) -> None:
        d, ctx = self.diagram, self.context
        push = self._push_torque if self._push_end is not None else np.zeros(3)
        d.GetInputPort("disturbance_torque").FixValue(ctx, push)
        d.GetInputPort("controller_gains").FixValue(ctx, self.gains)
        if self._has_jump:
            d.GetInputPort("jump_go").FixValue(ctx, np.array([self._go]))

    def _clicked(self, name: str) -> int:
        n = self.meshcat.GetButtonClicks(name)
        new = n - self._clicks[name]
        self._clicks[name] = n
        return new

    def push_torque(self) -> np.ndarray:
        """The torque [N m, world] of a push with the sliders' impulse and direction."""
        impulse = self.meshcat.GetSliderValue(PUSH_IMPULSE) * 1e-3
        a = math.radians(self.meshcat.GetSliderValue(PUSH_DIRECTION))
        axis = np.array([-math.sin(a), math.cos(a), 0.0])  # e_z x (cos a, sin a, 0)
        return impulse / PUSH_DURATION * axis

    def config_for(self, values: Dict[str, float]):
        """A copy of the controller config with the knobs at ``values`` (display units);
        a knob at its starting slider value keeps the config's exact value."""
        c = copy.deepcopy(self._config)
        for k in self.knobs:
            if values[k.label] != self._knob_start[k.label]:
                _set(c, k.path, float(values[k.label]) * k.scale)
        return c

    def gains_for(self, values: Dict[str, float]) -> np.ndarray:
        """The law's gain vector for the knobs at ``values``: the config copy turned into
        the law by the same factory as every run."""
        s = dataclasses.replace(self.scenario, controller=self.config_for(values))
        return np.asarray(scenario_controller(s, self.sd.cube).gain_vector(), float)

    def poll(self) -> None:
        """Read the buttons and sliders and act on them."""
        if self._clicked(STOP):
            self.stopped = True
        if self._clicked(RESET):
            self.reset()
        if self._has_jump and self._clicked(JUMP):
            self._go = 1.0
            self._fix_inputs()
        values = {k.label: self.meshcat.GetSliderValue(k.label) for k in self.knobs}
        if values != self._knob_values:
            try:
                gains = self.gains_for(values)
            except (ValueError, RuntimeError) as e:  # e.g. an LQR design that does not stabilize
                print(f"[play] gains not changed: {e}", file=sys.stderr)
            else:
                self.gains = gains
                self._fix_inputs()
            self._knob_values = values
        if self._clicked(PUSH):
            self.push_count += 1
            self._push_end = self.context.get_time() + PUSH_DURATION
            self._push_torque = self.push_torque()
            self._fix_inputs()

    def reset(self) -> None:
        """The scenario's initial state and time, and Drake's Initialize; the jump waits
        for its button again; the sliders keep their gains."""
        self.context.SetTimeStateAndParametersFrom(self._initial)
        self._go, self._push_end = 0.0, None
        self._fix_inputs()
        if self.diagram.HasSubsystemNamed("meshcat_extras"):
            self.diagram.GetSubsystemByName("meshcat_extras").clear_trail()
        self.simulator.Initialize()

    # ------------------------------------------------------------------ the loop
    def step(self, dt: float = FRAME) -> None:
        """Advance ``dt`` simulated seconds (ending a push's window exactly on time)."""
        self._frame_start = self.context.get_time()
        t1 = self._frame_start + dt
        if self._push_end is not None and self._push_end <= t1 + 1e-9:
            self.simulator.AdvanceTo(self._push_end)
            t1 = max(t1, self._push_end)
            self._push_end = None
            self._fix_inputs()
        self.simulator.AdvanceTo(t1)
        self.played += self.context.get_time() - self._frame_start
        self._frame_start = None
        self.update_readout()

    def run(self, duration: Optional[float] = None, realtime: bool = True) -> None:
        """Poll and step until Stop, ``duration`` simulated seconds more, or Ctrl-C."""
        self.simulator.set_target_realtime_rate(1.0 if realtime else 0.0)
        remaining = math.inf if duration is None else float(duration)
        try:
            while True:
                self.poll()
                if self.stopped or remaining < 1e-9:
                    return
                dt = min(FRAME, remaining)
                self.step(dt)
                remaining -= dt
        except KeyboardInterrupt as e:  # Ctrl-C stops; a SIGTERM (a subclass) goes on up
            if type(e) is not KeyboardInterrupt:
                raise
            if self._frame_start is not None:  # the part of the frame played
                self.played += self.context.get_time() - self._frame_start
                self._frame_start = None
            self.stopped = True

    # --------------------------------------------------------------- the readout
    def readout(self) -> dict:
        """The tilt from the target [deg], the wheel speeds [rpm] and the mode (the jump
        supervisor's; without one, ``balancing`` or ``fallen``)."""
        x = self.sd.cube.plant.GetPositionsAndVelocities(self._plant_context)
        tilt = physics.tilt_from_vertical(self.sd.cube, self._plant_context, self._up0)
        if self._mode_port is not None:
            mode = int(round(self._eval(self._mode_port)[0]))
            name = MODE_NAMES[mode]
        else:
            mode = int(self._eval(self._fallen_port)[0] > 0.5)
            name = ("balancing", "fallen")[mode]
        return {"t_s": self.context.get_time(), "tilt_deg": math.degrees(tilt),
                "wheel_speed_rpm": [float(x[v] * RPM) for v in self._wheel_v],
                "mode": name, "mode_index": mode}

    def _eval(self, port):
        return port.Eval(port.get_system().GetMyContextFromRoot(self.context))

    def update_readout(self) -> dict:
        r = self.readout()
        m = self.meshcat
        m.SetSliderValue(TILT, r["tilt_deg"])
        for i, w in enumerate(r["wheel_speed_rpm"]):
            m.SetSliderValue(wheel_readout(i), w)
        label = mode_readout(r["mode"])
        if label != self._mode_label:
            if self._mode_label is not None:
                m.DeleteButton(self._mode_label)
            m.AddButton(label)
            self._mode_label = label
        return r

    @property
    def lying(self) -> bool:
        """The jump (or the whole jump-up's) supervisor is in LYING."""
        return self._mode_port is not None and int(round(self._eval(self._mode_port)[0])) == LYING


def play(s: Scenario, meshcat, duration: Optional[float] = None, realtime: bool = True) -> PlaySession:
    """Run ``s`` live in ``meshcat`` until Stop, ``duration`` seconds or Ctrl-C."""
    session = PlaySession(s, meshcat)
    session.run(duration, realtime)
    return session
