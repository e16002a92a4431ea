"""Each discrete law once: a pure, scalar-generic step with no Drake context inside.

``base``: the Law interface; ``imu``, ``encoder``: sensor error models and the wheel
observer; ``filters``: the AHRS's low-pass filters; ``estimators``: the three attitude
estimators and the true state; ``controller``: the tick rule every controller shares
(start, gate, bad samples, fall latch, saturation); ``pid``, ``lqr``, ``corner``: the
controllers; ``supervisor``: the jump-up and catch state machines; ``chain``: the
whole jump-up face -> edge -> corner around the jump supervisor; ``brake``: the pads'
servo logic; ``excitation``: sysid's multisine on the command.
"""
