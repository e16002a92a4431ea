"""Motor and driver models (cubli_drake.station.drive): paper 000's armature circuit, paper
003's current driver and friction, their saturations, and the reaction through the plant."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cubli_drake.station.drive import (
    KE_RESOLUTION,
    MotorConfigError,
    TorqueMotorConstants,
    VoltageMotorConstants,
    WheelFrictionModel,
    build_torque_motor,
    build_voltage_motor,
    make_motor,
    motor_diagram,
    motor_law,
    torque_constants,
    voltage_constants,
)
from cubli_drake.model.physics import angular_momentum_about_origin
from cubli_drake.model.plant import PlantConfig, add_cube_plant, mass_properties, set_equilibrium
from cubli_drake.model.robot import load_robot

# Paper 000 Table 1 and section 5; paper 003 Table 2 and section V.
K_T, R_M, L_A, K_E_TABLE, N_PULLEY, V_SUPPLY = 38.6e-3, 0.8158, 3.6e-3, 1.78e-2, 30.0, 20.0
C_W = 0.6e-3
TAU_C, B_W, C_D = 2.46e-3, 1.06e-5, 1.70e-8
RPM = 2 * math.pi / 60


def eq76(w):
    """Paper 003 eq. (76), as printed."""
    w = np.asarray(w, float)
    return np.sign(w) * (TAU_C + B_W * np.abs(w) + C_D * w ** 2)


def evaluate(system, command, speed):
    """A motor diagram's outputs for fixed inputs (no state)."""
    ctx = system.CreateDefaultContext()
    system.GetInputPort("command").FixValue(ctx, np.asarray(command, float))
    system.GetInputPort("wheel_speed").FixValue(ctx, np.asarray(speed, float))
    return {system.get_output_port(i).get_name(): system.get_output_port(i).Eval(ctx).copy()
            for i in range(system.num_output_ports())}


def cube1d_voltage(**kw):
    return voltage_constants(load_robot("cube1d").motor, **kw)


# ------------------------------------------------------------------ K_e and n (paper 000)


def test_back_emf_reading_is_si_and_allows_3000_rpm():
    si = cube1d_voltage()
    assert si.back_emf_constant == pytest.approx(K_T)  # K_e [V s/rad] = K_t [N m/A]
    assert si.no_load_speed == pytest.approx(V_SUPPLY / K_T)  # 518.1 rad/s
    assert si.no_load_speed / RPM == pytest.approx(4948, abs=1)
    assert si.no_load_speed > 3000 * RPM  # Figs. 17 and 19
    # The printed reading cannot reach the experiment's 3000 rpm.
    printed = cube1d_voltage(back_emf="printed")
    assert printed.back_emf_constant == pytest.approx(K_E_TABLE * N_PULLEY)
    assert printed.no_load_speed == pytest.approx(37.45, abs=0.01)
    assert printed.no_load_speed < 3000 * RPM
    assert cube1d_voltage(back_emf="table").no_load_speed == pytest.approx(V_SUPPLY / K_E_TABLE)
    assert "K_e = K_t = 38.6e-3" in KE_RESOLUTION


def test_electrical_time_constant_and_stall_torque_constants():
    c = cube1d_voltage()
    assert c.electrical_time_constant == pytest.approx(L_A / R_M)
    assert c.electrical_time_constant == pytest.approx(4.41e-3, abs=0.01e-3)
    assert c.stall_torque == pytest.approx(K_T * V_SUPPLY / R_M)  # 0.9463 N m


# --------------------------------------------------------------------- voltage motor


# The floor rig's settling is accurate to ~2e-4: with the body held at the hinge limit,
# the SAP solve (apparently its relative tolerance, ~1e-6 of the momentum) swallows a torque
# below ~1e-6 I_w w / h (1.7e-4 N m at 518 rad/s, h = 1 ms), so the wheel stops 0.09 rad/s
# short of V / K_e (measured 518.045 against 518.135).  Away from the limit (ball pivot,
# upright hinge) the same torque is applied in full.
SETTLE_REL = 1e-3


def run_cube1d(command, duration=2.0, joint_damping=False, **motor_kw):
    """cube1d lying on the floor on its hinge, a constant motor command; final wheel speed."""
    b = DiagramBuilder()
    cube = add_cube_plant(b, load_robot("cube1d"), PlantConfig(pivot="hinge", joint_damping=joint_damping))
    motor = make_motor(b, cube, signals=["voltage"], **motor_kw)
    src = b.AddSystem(ConstantVectorSource(np.atleast_1d(np.asarray(command, float))))
    b.Connect(src.get_output_port(), motor.command)
    volts = LogVectorOutput(motor.voltage, b, 0.01)
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pc = cube.plant.GetMyMutableContextFromRoot(ctx)
    set_equilibrium(cube, pc, "lying")
    lying = cube.pivot_joint.get_angle(pc)
    sim.AdvanceTo(duration)
    # The reaction presses the body into the floor: it stays lying.
    assert cube.pivot_joint.get_angle(pc) == pytest.approx(lying, abs=1e-5)
    return cube.wheel_joints[0].get_angular_rate(pc), volts.FindLog(ctx).data()[0], motor


@pytest.mark.parametrize("driver, command", [("compensated", 100.0), ("voltage", 20.0),
                                             ("pwm", 100.0)])
def test_no_load_speed_is_supply_over_back_emf(driver, command):
    """Full voltage, no friction anywhere: the wheel settles where K_e w = V."""
    speed, volts, motor = run_cube1d(command, driver=driver, include_viscous=False)
    assert np.all(volts[1:] == pytest.approx(V_SUPPLY))
    assert speed == pytest.approx(V_SUPPLY / K_T, rel=SETTLE_REL)  # 518.1 rad/s = 4948 rpm
    assert speed == pytest.approx(motor.constants.no_load_speed, rel=SETTLE_REL)
    assert speed > 3000 * RPM


def test_printed_back_emf_caps_the_wheel_at_358_rpm():
    speed, _, _ = run_cube1d(100.0, duration=0.5, include_viscous=False, back_emf="printed")
    assert speed == pytest.approx(V_SUPPLY / (K_E_TABLE * N_PULLEY), rel=SETTLE_REL)  # 37.45


@pytest.mark.parametrize("joint_damping, include_viscous, dampers", [
    (False, None, 1),  # the motor applies C_w (the plant does not)
    (True, None, 1),  # the plant applies C_w, the motor does not
    (True, True, 2),  # forced: applied twice
])
def test_viscous_friction_counted_once(joint_damping, include_viscous, dampers):
    """With C_w the speed settles at K_t V / R / (K_t K_e / R + C_w) = 390 rad/s."""
    speed, _, motor = run_cube1d(100.0, joint_damping=joint_damping,
                                 include_viscous=include_viscous)
    expected = (K_T * V_SUPPLY / R_M) / (K_T * K_T / R_M + dampers * C_W)
    assert speed == pytest.approx(expected, rel=SETTLE_REL)
    assert motor.friction_model.include_viscous == (not joint_damping or bool(include_viscous))


def test_torque_speed_line_and_stall_torque():
    c = cube1d_voltage()
    motor = build_voltage_motor(c, 1, driver="voltage")
    w0 = V_SUPPLY / K_T
    speeds = np.array([0.0, 0.25, 0.5, 0.75, 1.0, 1.2]) * w0
    torques = np.array([evaluate(motor, [V_SUPPLY], [w])["torque"][0] for w in speeds])
    # Stall torque K_t V / R_m = 0.94631 N m (the spec's torque_limit 0.946310 is it,
    # rounded: they differ by 4e-7 relative).
    assert torques[0] == pytest.approx(K_T * V_SUPPLY / R_M, rel=1e-5)
    # T = K_t / R_m (V - K_e w): a line through the stall torque and the no-load speed.
    assert torques == pytest.approx(K_T / R_M * (V_SUPPLY - K_T * speeds), rel=1e-5, abs=1e-12)
    slope = np.polyfit(speeds, torques, 1)[0]
    assert slope == pytest.approx(-K_T * K_T / R_M, rel=1e-5)
    assert torques[4] == pytest.approx(0.0, abs=1e-12)
    assert torques[5] < 0  # above the no-load speed the motor brakes (generates)
    assert torques == pytest.approx(c.steady_torque(V_SUPPLY, speeds), rel=1e-12)


def test_supply_voltage_saturates_the_driver():
    c = cube1d_voltage()
    comp = build_voltage_motor(c, 2, driver="compensated")
    out = evaluate(comp, [10.0, -10.0], [100.0, 100.0])
    assert out["voltage"] == pytest.approx([V_SUPPLY, -V_SUPPLY])
    # +20 V against 3.86 V of back-EMF: 0.763 N m; -20 V adds to it: 29 A, 1.13 N m,
    # held at the torque limit (0.946 N m).
    assert out["torque"] == pytest.approx([K_T / R_M * (20.0 - K_T * 100.0), -c.torque_limit])
    # Inside the envelope the compensated driver delivers the command exactly ...
    out = evaluate(comp, [0.1, -0.2], [100.0, -250.0])
    assert out["torque"] == pytest.approx([0.1, -0.2], rel=1e-12)
    assert out["voltage"] == pytest.approx(
        R_M / K_T * np.array([0.1, -0.2]) + K_T * np.array([100.0, -250.0]))
    assert out["current"] == pytest.approx(np.array([0.1, -0.2]) / K_T)
    # ... while the plain PWM driver loses K_t K_e w / R_m to the back-EMF (eq. (6)).
    pwm = build_voltage_motor(c, 1, driver="pwm")
    assert evaluate(pwm, [0.1], [100.0])["torque"][0] == pytest.approx(
        0.1 - K_T * K_T / R_M * 100.0, rel=1e-12)
    assert evaluate(pwm, [5.0], [0.0])["voltage"][0] == V_SUPPLY


def test_torque_limit_clips_regenerative_current():
    """+20 V against a wheel at -300 rad/s would draw 38.7 A (1.49 N m): clipped."""
    c = cube1d_voltage()
    motor = build_voltage_motor(c, 1, driver="voltage")
    out = evaluate(motor, [V_SUPPLY], [-300.0])
    assert (V_SUPPLY + K_T * 300.0) / R_M * K_T > 1.4
    assert out["torque"][0] == pytest.approx(c.torque_limit)  # 0.946310 N m, the spec's
    assert out["current"][0] == pytest.approx(c.torque_limit / K_T)
    limited = build_voltage_motor(dataclasses.replace(c, current_limit=5.0), 1, driver="voltage")
    assert evaluate(limited, [V_SUPPLY], [0.0])["torque"][0] == pytest.approx(5.0 * K_T)


def test_inductance_is_a_first_order_current_lag():
    c = cube1d_voltage()
    h = 1e-3
    motor = build_voltage_motor(c, 1, driver="voltage", include_inductance=True, time_step=h)
    ctx = motor.CreateDefaultContext()
    motor.GetInputPort("command").FixValue(ctx, [V_SUPPLY])
    motor.GetInputPort("wheel_speed").FixValue(ctx, [0.0])
    sim = Simulator(motor, ctx)
    tau_e = L_A / R_M
    for k in (1, 5, 20):
        sim.AdvanceTo(k * h)
        i = motor.GetOutputPort("current").Eval(ctx)[0]
        assert i == pytest.approx(V_SUPPLY / R_M * (1 - math.exp(-k * h / tau_e)), rel=1e-9)
    # One 5 ms controller period reaches 68 % of the step.
    assert 1 - math.exp(-5e-3 / tau_e) == pytest.approx(0.678, abs=1e-3)


# ---------------------------------------------------------------------- torque motor


def test_torque_motor_saturates_at_the_limit():
    usp = torque_constants(load_robot("cubli_usp").motor)
    assert usp.max_torque == 0.5  # paper 003 section V
    motor = build_torque_motor(usp, 3)
    out = evaluate(motor, [2.0, -2.0, 0.3], [0.0, 0.0, 0.0])
    assert out["torque"] == pytest.approx([0.5, -0.5, 0.3])
    assert "current" not in out  # paper 003 gives no K_t
    eth = torque_constants(load_robot("cubli_eth").motor)
    assert eth.max_torque == pytest.approx(25.1e-3 * 5.0)  # K_m x current limit
    out = evaluate(build_torque_motor(eth, 3), [1.0, -0.05, 0.0], [0.0] * 3)
    assert out["torque"] == pytest.approx([0.1255, -0.05, 0.0])
    assert out["current"] == pytest.approx([5.0, -0.05 / 25.1e-3, 0.0])
    assert TorqueMotorConstants().max_torque == math.inf


SPEEDS = np.array([3.0, 10.0, 30.0, 100.0, 300.0, 500.0])


def test_friction_is_eq76_with_table2_and_odd():
    spec = load_robot("cubli_usp")
    friction = WheelFrictionModel.from_spec(spec.wheel_friction, include_viscous=True)
    assert (friction.coulomb, friction.viscous, friction.drag) == (TAU_C, B_W, C_D)
    motor = build_torque_motor(torque_constants(spec.motor), len(SPEEDS), friction=friction)
    cmd = np.full(len(SPEEDS), 0.1)
    for sign in (1.0, -1.0):
        out = evaluate(motor, cmd, sign * SPEEDS)
        assert out["friction"] == pytest.approx(eq76(sign * SPEEDS), rel=1e-12)
        assert out["torque"] == pytest.approx(cmd - eq76(sign * SPEEDS), rel=1e-12)
    # e.g. 300 rad/s: 2.46e-3 + 3.18e-3 + 1.53e-3 = 7.17e-3 N m.
    assert friction.torque(300.0) == pytest.approx(7.1706e-3, rel=1e-4)
    # Smooth near zero: odd, monotone, bounded by tau_c there, zero at rest.
    w = np.linspace(-1.0, 1.0, 201)
    f = friction.torque(w)
    assert f == pytest.approx(-friction.torque(-w), abs=1e-18)
    assert np.all(np.diff(f) > 0) and friction.torque(0.0) == 0.0
    assert friction.torque(friction.speed_band) == pytest.approx(
        math.tanh(1.0) * (TAU_C + C_D * 0.01) + B_W * 0.1)


def test_friction_leaves_viscous_to_the_plant_by_default():
    b = DiagramBuilder()
    cube = add_cube_plant(b, load_robot("cubli_usp"), PlantConfig(pivot="ball"))  # joint damping on
    motor = make_motor(b, cube)
    assert not motor.friction_model.include_viscous
    out = evaluate(motor_diagram(motor.law, 3), np.zeros(3), SPEEDS[3:])
    assert out["friction"] == pytest.approx(eq76(SPEEDS[3:]) - B_W * SPEEDS[3:], rel=1e-12)
    assert cube.wheel_joints[0].default_damping() == B_W


def spin_down(joint_damping, include_viscous, w0=300.0, duration=0.5):
    """cubli_usp on its corner, no gravity, wheel 1 spinning, zero command: speed lost."""
    b = DiagramBuilder()
    cube = add_cube_plant(b, load_robot("cubli_usp"), PlantConfig(pivot="ball", gravity=0.0,
                                                      joint_damping=joint_damping))
    motor = make_motor(b, cube, include_viscous=include_viscous)
    src = b.AddSystem(ConstantVectorSource(np.zeros(3)))
    b.Connect(src.get_output_port(), motor.command)
    sim = Simulator(b.Build())
    pc = cube.plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    set_equilibrium(cube, pc, "corner")
    cube.wheel_joints[0].set_angular_rate(pc, w0)
    sim.AdvanceTo(duration)
    return w0 - cube.wheel_joints[0].get_angular_rate(pc)


def test_viscous_not_double_counted_in_the_loop():
    plant_applies = spin_down(joint_damping=True, include_viscous=None)
    motor_applies = spin_down(joint_damping=False, include_viscous=None)
    both = spin_down(joint_damping=True, include_viscous=True)
    # The same friction either way (implicit damping in the plant vs explicit here).
    assert plant_applies == pytest.approx(motor_applies, rel=2e-3)
    # Eq. (76) at the run's mean speed, over 0.5 s on I_w = 1.25e-4 kg m^2: ~28 rad/s
    # (the body's counter-rotation makes the effective inertia ~1 % smaller).
    I_w, T = 1.25e-4, 0.5
    mean = 300.0 - plant_applies / 2
    assert plant_applies == pytest.approx(T * eq76(mean) / I_w, rel=0.03)
    # Twice b_w: 1.41 times the loss.
    mean_both = 300.0 - both / 2
    assert both / plant_applies == pytest.approx(
        (eq76(mean_both) + B_W * mean_both) / eq76(mean), rel=0.01)


# ------------------------------------------------------------- reaction through the plant


def wheel_axial_momenta(cube, pc):
    """Each wheel's angular momentum about its centre of mass, along its spin axis [N m s]."""
    plant, out = cube.plant, []
    for joint in cube.wheel_joints:
        wheel = joint.child_body()
        M = wheel.default_spatial_inertia()
        I_cm = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        R = plant.EvalBodyPoseInWorld(pc, wheel).rotation().matrix()
        w = plant.EvalBodySpatialVelocityInWorld(pc, wheel).rotational()
        axis = R @ joint.revolute_axis()  # the axis in the wheel frame, fixed there
        out.append(axis @ (R @ I_cm @ R.T @ w))
    return np.array(out)


def test_reaction_torque_acts_on_the_body():
    """No gravity, ball pivot: each wheel's torque tau for t gives its wheel tau t of spin
    momentum and takes tau t from the rest of the robot about that axis; the total stays
    zero."""
    b = DiagramBuilder()
    # Joint damping off: all the wheel friction is in the motor's logged torque.
    cube = add_cube_plant(b, load_robot("cubli_usp"), PlantConfig(pivot="ball", gravity=0.0,
                                                      joint_damping=False))
    motor = make_motor(b, cube)
    assert motor.friction_model.include_viscous
    command = np.array([0.05, -0.03, 0.02])
    src = b.AddSystem(ConstantVectorSource(command))
    b.Connect(src.get_output_port(), motor.command)
    h = cube.plant.time_step()
    torque_log = LogVectorOutput(motor.torque, b, h)
    sim = Simulator(b.Build())
    ctx = sim.get_mutable_context()
    pc = cube.plant.GetMyMutableContextFromRoot(ctx)
    set_equilibrium(cube, pc, "corner")
    R0 = cube.plant.EvalBodyPoseInWorld(pc, cube.body).rotation().matrix()
    t = 0.1
    sim.AdvanceTo(t)
    data = torque_log.FindLog(ctx).data()
    impulse = data[:, :-1].sum(axis=1) * h  # the torque held over each plant step
    # Friction (eq. (76), ~2.5 mN m once the wheels turn) is part of the delivered torque.
    assert np.all(np.abs(impulse - command * t) < eq76(50.0) * t)
    assert np.all(np.sign(impulse) == np.sign(command))
    # The motor torque acts on the wheel: its axial momentum gains exactly the impulse.
    spin = wheel_axial_momenta(cube, pc)
    assert spin == pytest.approx(impulse, rel=1e-6)
    # Total angular momentum about the pivot stays zero (to the solver's tolerance:
    # measured 1.4e-8 against 5e-3 N m s moved) ...
    h_total = angular_momentum_about_origin(cube, pc)
    assert np.linalg.norm(h_total) < 1e-5 * np.linalg.norm(impulse)
    # ... so the rest of the robot (the body, carrying the wheels) got -tau t about each
    # wheel's axis.
    R1 = cube.plant.EvalBodyPoseInWorld(pc, cube.body).rotation().matrix()
    axes_W = R1 @ mass_properties(cube.robot).wheel_axes_B.T  # columns
    rest = h_total - axes_W @ spin
    assert axes_W.T @ rest == pytest.approx(-impulse, rel=1e-3)  # measured 1e-5
    assert not np.allclose(R0, R1, atol=1e-3)  # the body did turn


# ------------------------------------------------------------------ structure, bad inputs


def leaf_names(diagram):
    return [s.get_name() for s in diagram.GetSystems()]


def test_the_drive_is_two_systems_with_named_ports_and_autodiff():
    """make_motor adds a Multiplexer and one SymbolicVectorSystem (two leaf systems), and
    one more per extra signal asked for; the torque system converts to AutoDiffXd."""
    b = DiagramBuilder()
    cube = add_cube_plant(b, load_robot("cube1d"), PlantConfig(pivot="hinge"))
    before = b.GetSystems()
    motor = make_motor(b, cube)
    added = [s for s in b.GetSystems() if s not in before]
    assert sorted(type(s).__name__ for s in added) == ["Multiplexer", "SymbolicVectorSystem"]
    assert sorted(s.get_name() for s in added) == ["motor", "motor_inputs"]
    assert motor.model == "voltage" and motor.driver == "compensated"
    assert motor.system.get_name() == "motor" and motor.command.get_name() == "u0"
    assert motor.current is None and motor.voltage is None  # not asked for
    motor.system.ToAutoDiffXd()  # Linearize-compatible
    b = DiagramBuilder()
    cube = add_cube_plant(b, load_robot("cube1d"), PlantConfig(pivot="hinge"))
    before = b.GetSystems()
    motor = make_motor(b, cube, include_inductance=True, signals=["current", "voltage"])
    assert len([s for s in b.GetSystems() if s not in before]) == 4
    assert motor.system.num_discrete_state_groups() == 1  # the armature current
    for port in (motor.current, motor.voltage):
        assert port is not None
    full = build_voltage_motor(motor.constants, 1)
    assert [full.get_output_port(i).get_name() for i in range(full.num_output_ports())] == \
        ["torque", "motor_torque", "friction", "current", "voltage"]
    b = DiagramBuilder()
    usp = make_motor(b, add_cube_plant(b, load_robot("cubli_usp")), signals=["friction"])
    assert usp.model == "torque" and usp.friction is not None
    usp.system.ToAutoDiffXd()
    with pytest.raises(MotorConfigError, match=r"no signal 'voltage' in the torque model"):
        b = DiagramBuilder()
        make_motor(b, add_cube_plant(b, load_robot("cubli_usp")), signals=["voltage"])


def test_autodiff_gives_the_laws_slopes():
    """The motor diagram's AutoDiffXd Jacobian at zero: d torque / d command = 1 (the
    compensated driver, the current controller), d torque / d speed = -tau_c / w_s (the
    smoothed Coulomb friction's slope) and -K_t K_e / R_m for the PWM driver."""
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

    def jacobian(system, n):
        ad = system.ToAutoDiffXd()
        ctx = ad.CreateDefaultContext()
        seed = InitializeAutoDiff(np.zeros(2 * n)).reshape(-1)
        ad.GetInputPort("command").FixValue(ctx, seed[:n])
        ad.GetInputPort("wheel_speed").FixValue(ctx, seed[n:])
        return ExtractGradient(ad.GetOutputPort("torque").Eval(ctx))

    spec = load_robot("cubli_usp")
    friction = WheelFrictionModel.from_spec(spec.wheel_friction, include_viscous=False)
    J = jacobian(build_torque_motor(torque_constants(spec.motor), 3, friction=friction), 3)
    np.testing.assert_allclose(J, np.hstack([np.eye(3), -TAU_C / 0.1 * np.eye(3)]), rtol=1e-12)
    c = cube1d_voltage()
    J = jacobian(build_voltage_motor(c, 1, driver="pwm"), 1)
    np.testing.assert_allclose(J, [[1.0, -K_T * K_T / R_M]], rtol=1e-12)


# ------------------------------------------------ bit for bit: the law and the primitives


def primitive_chain(law, n):
    """The drive as it was built from Drake primitives (Gain, Adder, Saturation,
    LinearSystem, a SymbolicVectorSystem for the friction) before it became one
    SymbolicVectorSystem: an independent reference for the arithmetic, bit for bit."""
    from pydrake.symbolic import MakeVectorVariable, tanh
    from pydrake.systems.primitives import (Adder, Gain, LinearSystem, PassThrough,
                                            Saturation, SymbolicVectorSystem)

    b = DiagramBuilder()
    cmd = b.AddSystem(PassThrough(n))
    speed = b.AddSystem(PassThrough(n))
    b.ExportInput(cmd.get_input_port(), "command")
    b.ExportInput(speed.get_input_port(), "wheel_speed")

    def gain(k, port):
        g = b.AddSystem(Gain(k, n))
        b.Connect(port, g.get_input_port())
        return g.get_output_port()

    def add(p, q):
        s = b.AddSystem(Adder(2, n))
        b.Connect(p, s.get_input_port(0))
        b.Connect(q, s.get_input_port(1))
        return s.get_output_port()

    def saturate(limit, port):
        if not math.isfinite(limit):
            return port
        s = b.AddSystem(Saturation(-limit * np.ones(n), limit * np.ones(n)))
        b.Connect(port, s.get_input_port())
        return s.get_output_port()

    c = law.constants
    if law.model == "voltage":
        K_t, R, K_e, V = c.torque_constant, c.resistance, c.back_emf_constant, c.supply_voltage
        v = cmd.get_output_port()
        if law.driver != "voltage":
            v = gain(R / K_t, v)
            if law.driver == "compensated":
                v = add(v, gain(K_e, speed.get_output_port()))
        v = saturate(V, v)
        drive = add(v, gain(-K_e, speed.get_output_port()))
        if law.has_current_state:
            eye, h, tau_e = np.eye(n), law.time_step, c.electrical_time_constant
            a = math.exp(-h / tau_e)
            arm = b.AddSystem(LinearSystem(a * eye, (1.0 - a) / R * eye, eye, 0 * eye, h))
            b.Connect(drive, arm.get_input_port())
            i = arm.get_output_port()
        else:
            i = gain(1.0 / R, drive)
        tm = gain(K_t, saturate(c.max_current, i))
    else:
        tm = saturate(c.max_torque, cmd.get_output_port())
    f = law.friction
    if f.is_zero:
        torque = tm
    else:
        w = MakeVectorVariable(n, "w")
        out = []
        for wi in w:
            e = tanh(wi / f.speed_band) * (f.coulomb + f.drag * wi * wi)
            if f.include_viscous:
                e = e + f.viscous * wi
            out.append(e)
        fs = b.AddSystem(SymbolicVectorSystem(input=w, output=out))
        b.Connect(speed.get_output_port(), fs.get_input_port())
        torque = add(tm, gain(-1.0, fs.get_output_port()))
    b.ExportOutput(torque, "torque")
    return b.Build()


FRICTIONS = [WheelFrictionModel(),
             WheelFrictionModel(viscous=B_W, include_viscous=True),
             WheelFrictionModel(TAU_C, B_W, C_D, include_viscous=False),
             WheelFrictionModel(TAU_C, B_W, C_D, include_viscous=True),
             WheelFrictionModel(0.0, B_W, C_D, include_viscous=True),
             WheelFrictionModel(TAU_C, B_W, 0.0, include_viscous=True)]


def _laws():
    from cubli_drake.station.drive import MotorLaw

    c = cube1d_voltage()
    for f in FRICTIONS:
        for driver in ("compensated", "pwm", "voltage"):
            yield MotorLaw("voltage", c, f, driver)
        yield MotorLaw("voltage", dataclasses.replace(c, torque_limit=0.0), f, "compensated")
        yield MotorLaw("torque", torque_constants(load_robot("cubli_usp").motor), f)
        yield MotorLaw("torque", TorqueMotorConstants(), f)  # no limit
    yield MotorLaw("voltage", c, FRICTIONS[3], "compensated", include_inductance=True,
                   time_step=1e-3)


@pytest.mark.parametrize("law", list(_laws()), ids=lambda law: f"{law.model}-{law.driver}")
def test_the_drive_is_the_primitive_chain_bit_for_bit(law):
    """The motor's SymbolicVectorSystem gives exactly the doubles of the primitive chain
    it replaced (the trajectories stay bit-identical), over commands and speeds from
    deep in the saturations to zero, for every driver, limit and friction; and the
    numpy law (MotorLaw.evaluate, with the C library's tanh and pow as Drake's
    evaluation calls them) agrees exactly."""
    rng = np.random.default_rng(1)
    n = 64
    command = np.concatenate([rng.normal(0, 0.3, 16), rng.normal(0, 30, 16), np.zeros(8),
                              rng.uniform(-1, 1, 24) * 1e-3])
    speed = np.concatenate([rng.normal(0, 300, 24), rng.normal(0, 0.1, 16), np.zeros(8),
                            rng.normal(0, 5, 16)])
    ours = motor_diagram(law, n)
    theirs = primitive_chain(law, n)
    steps = 5 if law.has_current_state else 1
    for k in range(steps):  # with the armature current: its discrete updates too
        c1, c2 = ours.CreateDefaultContext(), theirs.CreateDefaultContext()
        for system, ctx in ((ours, c1), (theirs, c2)):
            system.GetInputPort("command").FixValue(ctx, command * (k + 1))
            system.GetInputPort("wheel_speed").FixValue(ctx, speed)
        if law.has_current_state:
            for system, ctx in ((ours, c1), (theirs, c2)):
                sim = Simulator(system, ctx)
                sim.AdvanceTo(k * law.time_step)
        a = ours.GetOutputPort("torque").Eval(c1)
        assert np.array_equal(a, theirs.GetOutputPort("torque").Eval(c2))
    if law.has_current_state:
        return
    assert np.array_equal(a, law.evaluate(command, speed)["torque"])


def test_the_station_drive_is_the_law():
    """The station's wheel_torque, from its one SymbolicVectorSystem reading the plant
    state, is the law evaluated on the state's wheel speeds, bit for bit; with the brake
    engaged the pads' torque (a second SymbolicVectorSystem on the same multiplexer) is
    -T_b tanh(w / w_s) on the braked wheel's generalized force."""
    from cubli_drake.laws.brake import BrakeConfig, pad_torque, slip_speed
    from cubli_drake.station.station import StationConfig, make_station

    spec = load_robot("cubli_eth")
    st = make_station(spec, StationConfig(plant=PlantConfig(pivot="ball"), imus=False,
                                          encoders=False, brake=BrakeConfig()))
    leaves = {s.get_name(): s for s in st.diagram.GetSystems()}
    assert {"drive_inputs", "motor", "brake_friction"} <= set(leaves)
    ctx = st.diagram.CreateDefaultContext()
    plant = st.cube.plant
    pc = plant.GetMyMutableContextFromRoot(ctx)
    speeds = np.array([250.0, -3.0, 0.04])
    for j, w in zip(st.cube.wheel_joints, speeds):
        j.set_angular_rate(pc, w)
    command = np.array([0.2, -0.05, 0.001])
    st.GetInputPort("wheel_torque_command").FixValue(ctx, command)
    st.GetInputPort("brake_command").FixValue(ctx, np.zeros(3))
    law = motor_law(st.cube)
    assert np.array_equal(st.GetOutputPort("wheel_torque").Eval(ctx),
                          law.evaluate(command, speeds)["torque"])
    # The pads read the same multiplexer: [command (3); engaged (3); plant state].
    mux = leaves["drive_inputs"]
    inputs = mux.get_output_port().Eval(mux.GetMyContextFromRoot(ctx)).copy()
    assert np.all(inputs[3:6] == 0.0)  # no brake engaged yet
    inputs[3] = 1.0  # brake 0 engaged
    pads = leaves["brake_friction"]
    probe = pads.CreateDefaultContext()
    pads.get_input_port().FixValue(probe, inputs)
    force = pads.get_output_port().Eval(probe)
    j = st.cube.plant.GetJointByName(spec.brakes[0].wheel_joint, st.cube.model)
    T_b = spec.brakes[0].friction_torque
    axial = mass_properties(spec).wheel_axial[spec.wheel_joints.index(spec.brakes[0].wheel_joint)]
    ws = slip_speed(BrakeConfig().slip_speed, T_b, plant.time_step(), float(axial))
    expected = np.zeros(plant.num_velocities())
    expected[j.velocity_start()] = pad_torque(1.0, speeds[0], T_b, ws)
    assert np.array_equal(force, expected)


@pytest.fixture(scope="module")
def cube1d():
    return add_cube_plant(DiagramBuilder(), load_robot("cube1d"), PlantConfig(pivot="hinge"))


def with_spec(cube, motor=None, friction=None):
    robot = cube.robot
    if motor:
        robot = dataclasses.replace(robot, motor=dataclasses.replace(robot.motor, **motor))
    if friction:
        robot = dataclasses.replace(
            robot, wheel_friction=dataclasses.replace(robot.wheel_friction, **friction))
    return dataclasses.replace(cube, robot=robot)


@pytest.mark.parametrize("motor, friction, kw, words", [
    ({"model": "stepper"}, None, {}, ["motor.model", "'stepper'"]),
    (None, None, {"model": "hydraulic"}, ["motor.model", "'hydraulic'"]),
    ({"resistance": -0.8}, None, {}, ["motor.resistance", "-0.8"]),
    ({"torque_constant": -1.0}, None, {}, ["motor.torque_constant", "-1.0"]),
    ({"supply_voltage": float("nan")}, None, {}, ["motor.supply_voltage", "nan"]),
    ({"torque_limit": -0.5}, None, {"model": "torque"}, ["motor.torque_limit", "-0.5"]),
    ({"resistance": 0.0}, None, {}, ["resistance", "positive", "0.0"]),
    (None, {"coulomb": -1e-3}, {}, ["wheel_friction.coulomb", "-0.001"]),
    (None, None, {"driver": "pid"}, ["driver", "'pid'"]),
    (None, None, {"back_emf": "per_krpm"}, ["back_emf", "'per_krpm'"]),
    (None, {"coulomb": 2.46e-3}, {"coulomb_speed_band": 1e-3},
     ["coulomb_speed_band", "0.001", "too narrow"]),
])
def test_bad_inputs_name_field_and_value(cube1d, motor, friction, kw, words):
    with pytest.raises(ValueError) as e:
        make_motor(DiagramBuilder(), with_spec(cube1d, motor, friction), **kw)
    assert isinstance(e.value, MotorConfigError)
    for w in words:
        assert w in str(e.value)


def test_bad_constants_in_direct_construction():
    with pytest.raises(MotorConfigError, match=r"inductance .*-1e-06"):
        build_voltage_motor(VoltageMotorConstants(K_T, R_M, K_T, V_SUPPLY, inductance=-1e-6), 1)
    with pytest.raises(MotorConfigError, match=r"torque_limit .*-1"):
        build_torque_motor(TorqueMotorConstants(torque_limit=-1.0), 1)
    with pytest.raises(MotorConfigError, match=r"coulomb_speed_band .*0"):
        WheelFrictionModel(coulomb=1e-3, speed_band=0.0).validate()
    with pytest.raises(MotorConfigError, match="num_wheels"):
        build_torque_motor(TorqueMotorConstants(), 0)
