"""Hypothesis strategies shared by the controller tests."""

import numpy as np
from hypothesis import strategies as st

from fieldplan.controller import RobotParams


@st.composite
def robots(draw):
    L = draw(st.floats(0.4, 3.0))
    W = draw(st.floats(0.4, 3.0))
    return RobotParams.default().replace(
        wheelbase_m=L, track_m=W, body_length_m=L + 0.4, body_width_m=W + 0.2,
        wheel_radius_m=draw(st.floats(0.1, 0.6)),
        frame_mass_kg=draw(st.floats(20.0, 2000.0)),
        wheel_mass_kg=draw(st.floats(1.0, 50.0)),
        frame_inertia_kgm2=draw(st.floats(1.0, 500.0)),
        wheel_inertia_kgm2=draw(st.floats(0.01, 5.0)),
    )


def angle_arrays(n):
    return st.lists(st.floats(-1.55, 1.55), min_size=n, max_size=n).map(np.array)
