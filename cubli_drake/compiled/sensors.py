"""Compiled twins of ``cubli_drake.sensors``: the IMU error model and the wheel encoder.

Each reads the configuration of the Python system it replaces (validated there) and
builds the same update as symbolic expressions (``block.BlockBuilder``).  Same ports,
same sampling instants, the same readings; the held state is stored as an offset from
its initial value (``block``), so a bias random walk can differ from the Python one by
~1e-16 over a long run.  ``tests/test_compiled.py`` checks them against the Python
systems.
"""

import math

from .block import BlockBuilder, clamp


def round_half_even(y):
    """numpy's ``round`` (ties to even) as an expression: floor(y + 1/2), one less at an
    exact tie with an odd result."""
    from pydrake.symbolic import floor, if_then_else, logical_and

    r = floor(y + 0.5)
    odd = r - 2.0 * floor(0.5 * r)
    return if_then_else(logical_and(r - y == 0.5, odd != 0.0), r - 1.0, r)


def add_compiled_imu_errors(builder, model):
    """The C++ twin of ``sensors.ImuErrorModel`` ``model`` (N IMUs at one rate).

    Ports as the Python model's: ``accel_true[_i]``, ``gyro_true[_i]``, ``noise``;
    ``accel[_i]``, ``gyro[_i]``, ``bias[_i]`` and, for N > 1, ``accel_stacked`` and
    ``gyro_stacked``.  The first sample at t = 0 is the ``initial`` state (the Python
    model's initialization event), written by ``CompiledBlock.initialize``.
    """
    n = model.num_imus
    sfx = (lambda i: "") if n == 1 else (lambda i: f"_{i}")
    blk = BlockBuilder(model.get_name() or "imu_errors", model.period)
    true = []
    for i in range(n):
        true.append(blk.input(f"accel_true{sfx(i)}", 3))
    for i in range(n):
        true.append(blk.input(f"gyro_true{sfx(i)}", 3))
    noise = blk.input("noise", 12 * n)
    x0 = model.initial_state()
    x = blk.state("x", x0)
    white, walk, scale, full, lsb = model.error_coefficients()

    def measure(i, bias, with_noise):
        """IMU i's 6 readings from its true signals, biases and (maybe) the noise."""
        t6 = list(true[i]) + list(true[n + i])  # accel, gyro
        out = []
        for a in range(6):
            k = 6 * i + a  # index in the 6-per-IMU measurement layout
            m = float(scale[k]) * t6[a] + bias[a]
            if with_noise and white[k] != 0.0:
                m = m + float(white[k]) * noise[12 * i + a]
            if math.isfinite(full[k]):
                m = clamp(m, -float(full[k]), float(full[k]))
            if lsb[k] > 0:
                m = round_half_even(m / float(lsb[k])) * float(lsb[k])
            out.append(m)
        return out

    nxt, init = [], []
    for i in range(n):
        bias = x[12 * i + 6: 12 * i + 12]
        new_bias = [b + float(walk[6 * i + a]) * noise[12 * i + 6 + a] if walk[6 * i + a] != 0.0 else b
                    for a, b in enumerate(bias)]
        nxt += measure(i, new_bias, True) + new_bias
        init += measure(i, bias, False) + bias
    blk.next_state("x", nxt)
    blk.initial("x", init)
    for i in range(n):
        blk.output(f"accel{sfx(i)}", x[12 * i: 12 * i + 3])
        blk.output(f"gyro{sfx(i)}", x[12 * i + 3: 12 * i + 6])
        blk.output(f"bias{sfx(i)}", x[12 * i + 6: 12 * i + 12])
    if n > 1:
        blk.output("accel_stacked", [v for i in range(n) for v in x[12 * i: 12 * i + 3]])
        blk.output("gyro_stacked", [v for i in range(n) for v in x[12 * i + 3: 12 * i + 6]])
    return blk.build(builder, twin_of=model)


def add_compiled_encoder(builder, encoder):
    """The C++ twin of ``sensors.WheelEncoder`` ``encoder``: ports ``wheel_state``,
    ``noise``; ``angle``, ``speed``."""
    from pydrake.symbolic import floor

    n, T, step = encoder.num_wheels, encoder.period, encoder.step
    cfg = encoder.config
    blk = BlockBuilder(encoder.get_name() or "wheel_encoders", T)
    ws = blk.input("wheel_state", 2 * n)
    noise = blk.input("noise", n)
    x = blk.state("x", [0.0] * (2 * n))
    angle = [floor(ws[i] / step) * step for i in range(n)]
    if cfg.velocity == "difference":
        speed = [(angle[i] - x[i]) / T for i in range(n)]
    else:
        speed = [ws[n + i] + cfg.speed_noise * noise[i] if cfg.speed_noise != 0.0 else 1.0 * ws[n + i]
                 for i in range(n)]
    blk.next_state("x", angle + speed)
    blk.initial("x", angle + [0.0] * n)
    blk.output("angle", x[:n])
    blk.output("speed", x[n:])
    return blk.build(builder, twin_of=encoder)
