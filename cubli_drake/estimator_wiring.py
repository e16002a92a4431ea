"""Wire IMUs, filters and the attitude estimators of cubli_drake.estimation into a diagram.

``add_estimators(builder, cube, names)`` adds the robot's IMUs (from its spec) and the
requested estimators, each fed as its paper does:

- ``ahrs`` (paper 000): the first IMU, accelerometer through the first-order 25 Hz
  low-pass, gyro through the second-order 40 Hz Butterworth (eq. 21), both at 200 Hz.
- ``complementary`` (paper 003): the first IMU, raw.
- ``multi_accelerometer`` (paper 001): every IMU of the spec (ETH: six), raw.
"""

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Multiplexer

from .estimation import ESTIMATORS, Ahrs, ComplementaryFilter, MultiAccelerometerTilt, TiltFusion
from .filters import make_butterworth, make_lowpass_first_order
from .plant import CubePlant
from .sensors import ImuConfig, ImuHandles, add_imus

# Paper 000 section 3.4 and eq. (21).
AHRS_ACCEL_CUTOFF_HZ = 25.0
AHRS_GYRO_CUTOFF_HZ = 40.0


@dataclass
class EstimatorHandles:
    imus: List[ImuHandles]
    estimators: Dict[str, TiltFusion] = field(default_factory=dict)


def add_estimators(
    builder: DiagramBuilder,
    cube: CubePlant,
    names: Sequence[str] = ESTIMATORS,
    imu_config: Optional[ImuConfig] = None,
    bias_window: float = 1.0,
    compiled: bool = False,
) -> EstimatorHandles:
    """Add the robot's IMUs and the named estimators; return their systems.

    ``compiled``: the IMU error models run as their C++ twins
    (``cubli_drake.compiled.sensors``); the estimators stay Python (a compiled AHRS
    measured slower than the Python one: docs/performance.md)."""
    for n in names:
        if n not in ESTIMATORS:
            raise ValueError(f"estimator: {n!r} is not one of {', '.join(ESTIMATORS)}")
    mounts = cube.robot.imus
    if not mounts:
        raise ValueError(f"robot {cube.robot.name!r} has no IMU in its spec (imus)")
    imus = add_imus(builder, cube, mounts,
                    [imu_config if imu_config is not None else ImuConfig(rate=m.rate) for m in mounts],
                    compiled=compiled)
    first = imus[0]
    period = 1.0 / first.rate
    out = EstimatorHandles(imus=imus)
    if "ahrs" in names:
        lpf = builder.AddSystem(make_lowpass_first_order(
            AHRS_ACCEL_CUTOFF_HZ, first.rate, size=3, method="rc", name="ahrs_accel_lowpass"))
        bwf = builder.AddSystem(make_butterworth(
            AHRS_GYRO_CUTOFF_HZ, first.rate, size=3, order=2, name="ahrs_gyro_butterworth"))
        ahrs = builder.AddSystem(Ahrs(first.X_BS, period=period, bias_window=bias_window))
        ahrs.set_name("ahrs")
        builder.Connect(first.accel, lpf.get_input_port())
        builder.Connect(first.gyro, bwf.get_input_port())
        builder.Connect(lpf.get_output_port(), ahrs.GetInputPort("accel"))
        builder.Connect(bwf.get_output_port(), ahrs.GetInputPort("gyro"))
        out.estimators["ahrs"] = ahrs
    if "complementary" in names:
        cf = builder.AddSystem(ComplementaryFilter(first.X_BS, period=period, bias_window=bias_window))
        cf.set_name("complementary")
        builder.Connect(first.accel, cf.GetInputPort("accel"))
        builder.Connect(first.gyro, cf.GetInputPort("gyro"))
        out.estimators["complementary"] = cf
    if "multi_accelerometer" in names:
        multi = builder.AddSystem(MultiAccelerometerTilt([h.X_BS for h in imus], period=period,
                                                         bias_window=bias_window))
        multi.set_name("multi_accelerometer")
        model = imus[0].error_model
        num_imus = getattr(model, "twin_of", model).num_imus
        if all(h.error_model is model for h in imus) and num_imus == len(imus) > 1:
            builder.Connect(model.GetOutputPort("accel_stacked"), multi.GetInputPort("accels"))
            builder.Connect(model.GetOutputPort("gyro_stacked"), multi.GetInputPort("gyros"))
        else:  # IMUs at different rates: stack them with Multiplexers
            for kind, port in (("accel", "accels"), ("gyro", "gyros")):
                mux = builder.AddSystem(Multiplexer([3] * len(imus)))
                mux.set_name(f"multi_accelerometer_{port}")
                for i, h in enumerate(imus):
                    builder.Connect(getattr(h, kind), mux.get_input_port(i))
                builder.Connect(mux.get_output_port(), multi.GetInputPort(port))
        out.estimators["multi_accelerometer"] = multi
    return out
