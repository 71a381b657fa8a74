"""Verdicts as data: why a candidate was kept or not, and the status of a leg.

A rejection reason is a record (:class:`Reason`: a kind, words, and where along the path and
in the field it applies), so that the report, the map and the counts read it without parsing
text; verdicts and statuses are str enums (they compare equal to, and serialise as, their
values).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Verdict(enum.StrEnum):
    ACCEPTED = "accepted"        # within the kappa and ICR limits and timed (or left untimed as slower)
    REJECTED = "rejected"        # a limit broken (see its reasons)
    DROPPED = "dropped"          # no clear smoothing of the sampled path


class LegStatus(enum.StrEnum):
    PLANNED = "planned"
    FAILED = "failed"


class ReasonKind(enum.StrEnum):
    KAPPA = "kappa"              # max kappa(delta) above the limit
    ICR = "icr"                  # the ICR closer to a wheel than d_min
    TIMING = "timing"            # TOPPRA found no timing
    TIMED_KAPPA = "timed_kappa"  # kappa above the limit on the timed trajectory (above the engagement speed)
    DIRECTION = "direction"      # drives in reverse where the plan is for forward only
    SMOOTHING = "smoothing"      # the smoothed path leaves free ground or touches a crop band
    NOT_TIMED = "not_timed"      # accepted, but slower than the chosen one whatever its timing


@dataclass(frozen=True)
class Reason:
    """Why a candidate was not chosen, as data.

    Parameters
    ----------
    kind : ReasonKind
        What kind of reason (kappa, ICR distance, clearance, timing...).
    message : str
        The words.
    s_m : float or None, optional
        Where along the path, m, when it is one place.
    xy : tuple of 2 floats or None, optional
        Where in local metres, when it is one place.
    """

    kind: ReasonKind
    message: str
    s_m: float | None = None
    xy: tuple[float, float] | None = None

    def __str__(self) -> str:
        return self.message

    def as_dict(self) -> dict:
        """The reason as plain values.

        Returns
        -------
        dict
            ``kind``, ``message``, ``s_m``, ``xy_m``.
        """
        return {"kind": self.kind.value, "message": self.message, "s_m": self.s_m,
                "xy_m": list(self.xy) if self.xy is not None else None}
