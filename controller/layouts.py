"""The packed layouts of the compiled kernels (fieldplan.controller.kernel_base and the kernel modules), named once: the packers,
the kernels, the time-series reader (fieldplan.controller.closed_loop) and the tests index them by these
names. Each is an IntEnum of offsets; a block of several slots is named by its first
offset, and ``SIZE`` is the length of the pack.
"""

from __future__ import annotations

import enum

#: Command status codes (the law's ``status``, Cmd.STATUS): plain ints, as the compiled loop
#: compares them with floats.
TRACKING, SINGULAR, LOW_SPEED = 0, 1, 2

#: The six steering pairs (wheel numbers 1-4: rear left, front left, front right, rear right)
#: whose angles can serve as the law's steering coordinates; index 0 is the paper's pair.
STEERING_PAIRS = ((1, 2), (1, 4), (1, 3), (2, 3), (2, 4), (3, 4))
#: ControllerPack.PAIR_MODE of a controller that chooses its pair (otherwise the pair's index).
BEST_PAIR = -1


class State(enum.IntEnum):
    """float64 (11,) chart-free state of a plant and the closed loop (fieldplan.controller.plants).

    The body moves with the twist speed * direction (vehicle frame); direction has unit length
    in the metric of fieldplan.controller.equations.twist_dot, so speed is the root mean square speed of
    the four wheel centres (m/s, signed). Every wheel rolls along its velocity, so the
    direction also fixes the four steering angles; it is defined at rest and for any motion,
    a sideways crab included.
    """

    X = 0                  # field frame, m
    Y = 1
    THETA = 2              # heading, rad
    SPEED = 3              # m/s
    DIRECTION = 4          # 3 slots: body twist per unit speed (1, 1, 1/m)
    WHEEL_RATES = 7        # 4 slots: the wheels' actual steering rates, rad/s (a servo's lag)
    SIZE = 11


class Chart(enum.IntEnum):
    """float64 (8,) coordinates of a state in the chart of a steering pair (i, j): what a plant
    integrates over a control period (fieldplan.controller.plant_kernels)."""

    X = 0
    Y = 1
    THETA = 2
    ETA = 3                # the chart's mobility input: twist = Sigma_p eta
    BETA = 4               # 2 slots: steering angles of wheels i, j, rad
    RATE = 6               # 2 slots: their actual steering rates, rad/s
    SIZE = 8


class RobotPack(enum.IntEnum):
    """float64 (25,) of fieldplan.controller.dynamics.pack_robot."""

    H = 0                  # half wheelbase, m
    G = 1                  # half track, m
    R = 2                  # wheel radius, m
    IW = 3                 # wheel inertia, kg m^2
    RATE = 4               # steering-rate limit, rad/s
    TORQUE = 5             # drive-torque limit, N m
    SPIN = 6               # wheel-speed limit, rad/s
    M = 7                  # M of (7), 9 slots, row-major
    XY = 16                # wheel positions (4, 2), 8 slots
    RHO2 = 24              # rho^2, the wheel centres' squared distance from the reference point, m^2
    SIZE = 25


class ControllerPack(enum.IntEnum):
    """float64 (10,) of fieldplan.controller.control.pack_controller."""

    KP = 0                 # 3 slots: x, y, theta
    KD = 3                 # 3 slots
    ENGAGEMENT = 6         # engagement speed, m/s
    STEER_GAIN = 7         # steering gain at low speed, 1/s
    ETA_GAIN = 8           # eta gain at low speed, 1/s
    KAPPA_SINGULAR = 9     # kappa above which delta counts as singular
    PAIR_MODE = 10         # index into STEERING_PAIRS, or BEST_PAIR
    HYSTERESIS = 11        # a better pair is taken when its kappa is this many times lower
    SIZE = 12


class PlantKind(enum.IntEnum):
    """Which plant a kernel integrates."""

    UNCERTAIN = 0          # the uncertain model (18): fieldplan.controller.UncertainPlant
    FULL_DYNAMICS = 1      # the dynamics (10) driven by torques: fieldplan.controller.FullDynamicsPlant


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
    """float64 (26,) command of one state, written by the control law."""

    NU = 0                 # eta acceleration in the pair's chart
    ZETA = 1               # 2 slots: steering rates of the pair's two wheels
    KAPPA = 3
    STATUS = 4             # fieldplan.controller.control TRACKING, SINGULAR, LOW_SPEED
    CLIPPED = 5            # 3 slots (0 or 1): steering rate, torque, wheel speed over the limit
    PEAK_RATE = 8          # the largest |steering rate|, rad/s
    H1 = 9
    PHI1 = 10              # Phi_1 . zeta part 1 (Phi_1 N1); PHI2 is part 2
    GAIN = 11              # 4 slots: drive gains
    RATES = 15             # 4 slots: the four steering rates, rad/s
    TORQUES = 19           # 4 slots: the four wheel torques, N m
    PHI2 = 23
    ETA = 24               # eta of the state the command is for, in the pair's chart
    PAIR = 25              # index into STEERING_PAIRS of the chart the law was written in
    SIZE = 26


class Rec(enum.IntEnum):
    """float64 (28,) record of one step of a run's time series."""

    STATE = 0              # 7 slots: x, y, theta, speed, direction (State's first seven)
    REF = 7                # 3 slots: reference x, y, theta
    KAPPA = 10
    NU = 11
    ZETA = 12              # 2 slots
    RATES = 14             # 4 slots
    TORQUES = 18           # 4 slots
    CLIPPED = 22           # 3 slots
    STATUS = 25            # the command's status (nan: no record)
    PAIR = 26              # the command's steering pair
    ETA = 27               # eta in that pair's chart
    SIZE = 28


class TrackStatus(enum.IntEnum):
    """What a command is (the law's statuses first, as fieldplan.controller.layouts gives them)."""

    TRACKING = TRACKING
    SINGULAR = SINGULAR
    LOW_SPEED = LOW_SPEED
    DONE = 3
    ABORT = 4


class Out(enum.IntEnum):
    """float64 (16,) of :meth:`fieldplan.controller.Tracker.command`."""

    TORQUES = 0            # 4 slots: drive torques of wheels 1-4, N m
    RATES = 4              # 4 slots: steering rates, rad/s
    WHEELS = 8             # 4 slots: the wheel angles the reference expects, rad
    STATUS = 12            # a TrackStatus
    POSITION_ERROR = 13    # |xi_ref - xi| in x, y, m
    HEADING_ERROR = 14     # theta_ref - theta in (-pi, pi], rad
    KAPPA = 15             # the law's kappa (inf at rest)
    SIZE = 16
