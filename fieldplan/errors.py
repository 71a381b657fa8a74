"""The base of every error fieldplan raises for bad input."""


class FieldplanError(ValueError):
    """Base of every error fieldplan raises for bad input: a file, a parameter, a value. The
    message names what is wrong in one line. (Failures of fieldplan itself are not
    FieldplanErrors.)

    >>> from fieldplan import FieldplanError, PlanConfig
    >>> try:
    ...     PlanConfig(candidates_per_leg=0)
    ... except FieldplanError as exc:
    ...     print(type(exc).__name__)
    PlanConfigError
    """
