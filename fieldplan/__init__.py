"""fieldplan: trajectories for a four-wheel-driven, four-wheel-steered field robot that keep
its feedback-linearization controller well-conditioned.

The work is in three packages: ``controller`` (the robot model of Bendtsen, Andersen and
Pedersen 2002, the tracking law, plants and the closed-loop simulator), ``fields`` (field files
in, the metric world, plans out) and ``planner`` (candidates, smoothing, scoring, timing, the
survey, evaluation). This package holds what all three share: the base of their errors.
"""

__version__ = "0.1.0"


class FieldplanError(ValueError):
    """Base of every error fieldplan raises for bad input: a file, a parameter, a value. The
    message names what is wrong in one line. (Failures of fieldplan itself are not
    FieldplanErrors.)"""


__all__ = ["FieldplanError", "__version__"]
