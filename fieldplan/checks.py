"""Range checks of parameters, written once: every parameter table (the robot, the plan
settings, the controller, the uncertainty) declares its ranges with :func:`setting` and checks
them with :func:`validate`; single values and arrays are checked by :func:`number` and
:func:`numbers`; the command line builds its options from the same declarations
(:func:`converter`), so a range and its message are the same everywhere.
"""

from __future__ import annotations

import dataclasses
import math
import numbers as _numbers

import numpy as np

from .errors import FieldplanError

_MISSING = dataclasses.MISSING


@dataclasses.dataclass(frozen=True)
class Range:
    """An allowed range of a number.

    Parameters
    ----------
    lo, hi : float
        The bounds (``-inf`` / ``inf``: none).
    lo_open, hi_open : bool
        Whether a bound itself is excluded.
    integer : bool
        Whether the number must be a whole number.
    unit : str
        Its unit, for messages and help ('' for none).
    """

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    unit: str = ""

    def __str__(self) -> str:
        lo_open, hi_open = self.lo_open or self.lo == -math.inf, self.hi_open or self.hi == math.inf
        fmt = lambda v: f"{int(v):d}" if self.integer and math.isfinite(v) else f"{v:g}"
        text = f"{'(' if lo_open else '['}{fmt(self.lo)}, {fmt(self.hi)}{')' if hi_open else ']'}"
        return text + (f" {self.unit}" if self.unit else "")

    def holds(self, v: float) -> bool:
        """Whether the float ``v`` lies in the range.

        Parameters
        ----------
        v : float
            The value.

        Returns
        -------
        bool
        """
        return math.isfinite(v) and (v > self.lo if self.lo_open else v >= self.lo) and \
            (v < self.hi if self.hi_open else v <= self.hi)


def number(name: str, value, rng: Range, *, what: str = "", error=FieldplanError):
    """``value`` as a float (an int with ``rng.integer``) when it is a number in ``rng``.

    Parameters
    ----------
    name : str
        The parameter's name, for the message.
    value : object
        What was given.
    rng : Range
        The allowed range.
    what : str, optional
        What kind of parameter, a prefix of the message ('robot parameter ', say).
    error : type, optional
        The FieldplanError subclass raised (default FieldplanError).

    Returns
    -------
    float or int
        The value.

    Raises
    ------
    FieldplanError
        (``error``) naming the parameter, what was given and the range, when it is not a number
        in the range (booleans are not numbers; nan and inf are never in a range).

    Examples
    --------
    >>> number("seed", 3, Range(0, 2 ** 31 - 1, integer=True))
    3
    >>> number("speed_m_s", -1.0, Range(0.0, 10.0, lo_open=True, unit="m/s"))
    Traceback (most recent call last):
    ...
    fieldplan.errors.FieldplanError: 'speed_m_s' = -1.0: expected a number in (0, 10] m/s
    """
    kind = "an integer" if rng.integer else "a number"
    ok_type = isinstance(value, _numbers.Integral) if rng.integer else isinstance(value, _numbers.Real)
    if isinstance(value, (bool, np.bool_)) or not ok_type or not rng.holds(float(value)):
        raise error(f"{what}{name!r} = {value!r}: expected {kind} in {rng}")
    return int(value) if rng.integer else float(value)


def numbers(name: str, value, rng: Range, *, width: int | None = None, what: str = "",
            error=FieldplanError) -> np.ndarray:
    """``value`` as a float array of one value or one per run, each in ``rng``.

    Parameters
    ----------
    name : str
        The parameter's name, for the message.
    value : array_like
        A number or numbers: shape () or (M,), or (width,) or (M, width) with ``width``.
    rng : Range
        The range every entry must lie in.
    width : int, optional
        The length of the last axis (none: a number or shape (M,)).
    what : str, optional
        A prefix of the message.
    error : type, optional
        The FieldplanError subclass raised.

    Returns
    -------
    numpy.ndarray
        The values, float64.

    Raises
    ------
    FieldplanError
        (``error``) when the shape is wrong or an entry is not a number in the range.

    Examples
    --------
    >>> numbers("delta_g", [1.1, 0.98, 0.98], Range(0.0, lo_open=True), width=3)
    array([1.1 , 0.98, 0.98])
    """
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise error(f"{what}{name!r} = {value!r}: expected numbers") from None
    if width is not None and (a.ndim not in (1, 2) or a.shape[-1] != width):
        raise error(f"{what}{name!r}: expected shape ({width},) or (M, {width}), got {a.shape}")
    if width is None and a.ndim > 1:
        raise error(f"{what}{name!r}: expected a number or shape (M,), got {a.shape}")
    flat = a.reshape(-1)
    bad = [float(v) for v in flat if not rng.holds(float(v))]
    if bad:
        raise error(f"{what}{name!r} = {bad[0]!r}: expected numbers in {rng}")
    return a


def setting(default=_MISSING, *, rng: Range | None = None, choices: tuple | None = None,
            help: str = "", flag: str | None = None):
    """A field of a parameter table (a frozen dataclass) with its range or choices and its help.

    Parameters
    ----------
    default : object, optional
        The default, stated here once (none: the field is required).
    rng : Range, optional
        The allowed range of a number.
    choices : tuple, optional
        The allowed values otherwise.
    help : str, optional
        What it is, for the command line's help and the robot file's comments.
    flag : str, optional
        Its command-line option (none: not an option).

    Returns
    -------
    dataclasses.Field
        The field, its metadata holding the rest.
    """
    meta = {"range": rng, "choices": choices, "help": help, "flag": flag}
    if default is _MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def validate(obj, *, what: str = "", error=FieldplanError, skip=()) -> None:
    """Check every field of the dataclass ``obj`` declared by :func:`setting`: a number is set
    to the float (or int) it is, a choice must be one of its choices. For a frozen dataclass's
    ``__post_init__``.

    Parameters
    ----------
    obj : dataclass instance
        The table.
    what : str, optional
        A prefix of the messages ('plan setting ', say).
    error : type, optional
        The FieldplanError subclass raised.
    skip : tuple of str, optional
        Fields checked by their owner instead.

    Raises
    ------
    FieldplanError
        (``error``) naming the first field out of its range or choices.
    """
    for f in dataclasses.fields(obj):
        if f.name in skip:
            continue
        rng, choices = f.metadata.get("range"), f.metadata.get("choices")
        if rng is None and choices is None:
            continue
        value = getattr(obj, f.name)
        if rng is not None:
            object.__setattr__(obj, f.name, number(f.name, value, rng, what=what, error=error))
        elif choices is not None and value not in choices:
            raise error(f"{what}{f.name!r} = {value!r}: expected one of {', '.join(map(str, choices))}")


def from_table(cls, data, *, source: str, what: str, error=FieldplanError, base=None):
    """A parameter table (a dataclass) from a mapping of its fields' names to values: unknown
    names refused, missing ones from ``base`` (else the dataclass's defaults), every error
    prefixed with where the mapping came from.

    Parameters
    ----------
    cls : type
        The dataclass.
    data : dict
        ``{name: value}``.
    source : str
        What the mapping came from (a file, a report's section), for the messages.
    what : str
        What its entries are ('parameters', 'plan settings'), for the messages.
    error : type, optional
        The FieldplanError subclass raised (the dataclass's own errors are re-raised as it).
    base : dict, optional
        Values for the names ``data`` does not give.

    Returns
    -------
    object
        ``cls(**values)``.

    Raises
    ------
    FieldplanError
        (``error``) if ``data`` is not a mapping, names an unknown entry or holds a bad value.
    """
    if not isinstance(data, dict):
        raise error(f"{source}: expected a table of {what}, got {type(data).__name__}")
    known = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - known)
    if unknown:
        raise error(f"{source}: unknown {what} {', '.join(map(repr, unknown))}; known: {', '.join(sorted(known))}")
    values = dict(base or {})
    values.update(data)
    try:
        return cls(**values)
    except error as exc:
        raise error(f"{source}: {exc}") from None


def word_values(text: str, words: dict, *, what: str, error=FieldplanError, integers=("seed",)) -> dict:
    """The fields a spec's text sets: ``word=value`` pairs separated by commas, each word
    naming a field (``words``: word to field name), each value a number (an integer for the
    words in ``integers``).

    Parameters
    ----------
    text : str
        The spec, e.g. ``slope=5,seed=2``.
    words : dict
        Word to field name.
    what : str
        What the spec is, for messages ("terrain").
    error : type, optional
        The exception raised.
    integers : tuple of str, optional
        The words whose values are whole numbers.

    Returns
    -------
    dict
        Field name to value.

    Raises
    ------
    FieldplanError
        (``error``) If a pair is not word=value, a word is unknown or a value not a number.

    Examples
    --------
    >>> word_values("slope=5, seed=2", {"slope": "slope_deg", "seed": "seed"}, what="terrain")
    {'slope_deg': 5.0, 'seed': 2}
    """
    out = {}
    for item in text.split(","):
        word, eq, value = item.partition("=")
        word = word.strip()
        if not eq or word not in words:
            raise error(f"{what}: expected word=value with words {', '.join(words)}; got {item.strip()!r}")
        try:
            out[words[word]] = int(value.strip()) if word in integers else float(value)
        except ValueError:
            raise error(f"{what} {word}: expected a number, got {value.strip()!r}") from None
    return out


def converter(name: str, rng: Range):
    """A command-line value's converter for a number in ``rng``: the text as a number, or
    argparse's error with the message of :func:`number`.

    Parameters
    ----------
    name : str
        The option's name, for the message.
    rng : Range
        The allowed range.

    Returns
    -------
    callable
        ``convert(text) -> float or int``.
    """
    import argparse

    def convert(text):
        try:
            value = int(text) if rng.integer else float(text)
        except ValueError:
            kind = "a whole number" if rng.integer else "a number"
            raise argparse.ArgumentTypeError(f"{name} must be {kind}, got {text!r}") from None
        try:
            return number(name, value, rng)
        except FieldplanError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return convert
