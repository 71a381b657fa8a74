"""The packed layouts of the compiled kernels (controller.kernels), named once: the packers,
the kernels, the time-series reader (controller.closed_loop) and the tests index them by these
names. Each is an IntEnum of offsets; a block of several slots is named by its first
offset, and ``SIZE`` is the length of the pack.
"""

from __future__ import annotations

import enum

#: Command status codes (the law's ``status``, Cmd.STATUS): plain ints, as the compiled loop
#: compares them with floats.
TRACKING, SINGULAR, LOW_SPEED = 0, 1, 2


class RobotPack(enum.IntEnum):
    """float64 (24,) of controller.dynamics.pack_robot."""

    H = 0                  # half wheelbase, m
    G = 1                  # half track, m
    R = 2                  # wheel radius, m
    IW = 3                 # wheel inertia, kg m^2
    RATE = 4               # steering-rate limit, rad/s
    TORQUE = 5             # drive-torque limit, N m
    SPIN = 6               # wheel-speed limit, rad/s
    M = 7                  # M of (7), 9 slots, row-major
    XY = 16                # wheel positions (4, 2), 8 slots
    SIZE = 24


class ControllerPack(enum.IntEnum):
    """float64 (10,) of controller.control.pack_controller."""

    KP = 0                 # 3 slots: x, y, theta
    KD = 3                 # 3 slots
    ENGAGEMENT = 6         # engagement speed, m/s
    STEER_GAIN = 7         # steering gain at low speed, 1/s
    ETA_GAIN = 8           # eta gain at low speed, 1/s
    KAPPA_SINGULAR = 9     # kappa above which delta counts as singular
    SIZE = 10


class PlantKind(enum.IntEnum):
    """Which plant a kernel integrates."""

    UNCERTAIN = 0          # the uncertain model (18): controller.UncertainPlant
    FULL_DYNAMICS = 1      # the dynamics (10) driven by torques: controller.FullDynamicsPlant


class PlantPack(enum.IntEnum):
    """float64 (6,) parameters of one run's plant (the plants' ``packed``); the slots mean
    one thing for each PlantKind."""

    G1 = 0                 # uncertain: Delta_g multipliers g1, g2, g3
    G2 = 1
    G3 = 2
    DELTA_F = 3            # uncertain: Delta_f, 1/s
    SERVO_TAU = 4          # uncertain: steering-servo time constant, s (0: none)
    G1_EFFECTIVE = 5       # uncertain: g1 seen through the eta loop
    MASS_SCALE = 0         # full dynamics: factor on all masses and inertias
    ROLL_FORCE = 1         # full dynamics: rolling-resistance force per wheel, N
    SIZE = 6


class Cmd(enum.IntEnum):
    """float64 (25,) command of one state, written by the control law."""

    NU = 0
    ZETA = 1               # 2 slots: zeta_1, zeta_2
    KAPPA = 3
    STATUS = 4             # controller.control TRACKING, SINGULAR, LOW_SPEED
    CLIPPED = 5            # 3 slots (0 or 1): steering rate, torque, wheel speed over the limit
    PEAK_RATE = 8          # the largest |steering rate|, rad/s
    H1 = 9
    PHI1 = 10              # Phi_1 . zeta part 1 (Phi_1 N1); PHI2 is part 2
    GAIN = 11              # 4 slots: drive gains
    RATES = 15             # 4 slots: the four steering rates, rad/s
    TORQUES = 19           # 4 slots: the four wheel torques, N m
    PHI2 = 23
    ETA = 24               # eta of the state the command is for
    SIZE = 25


class Rec(enum.IntEnum):
    """float64 (25,) record of one step of a run's time series."""

    STATE = 0              # 6 slots: x, y, theta, eta, beta_1, beta_2
    REF = 6                # 3 slots: reference x, y, theta
    KAPPA = 9
    NU = 10
    ZETA = 11              # 2 slots
    RATES = 13             # 4 slots
    TORQUES = 17           # 4 slots
    CLIPPED = 21           # 3 slots
    STATUS = 24            # the command's status (nan: no record)
    SIZE = 25
