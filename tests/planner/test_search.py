"""A search's solution path, interpolated from its vertices as OMPL interpolates it."""

import math

import numpy as np

from fieldplan.planner.search import interpolated_poses


def test_vertices_interpolated_as_ompl_does_to_the_bit():
    from ompl import base as ob
    from ompl import geometric as og
    rng = np.random.default_rng(0)
    for kind in ("se2", "r2"):
        for _ in range(150):
            space = ob.SE2StateSpace() if kind == "se2" else ob.RealVectorStateSpace(2)
            b = ob.RealVectorBounds(2)
            b.setLow(-50)
            b.setHigh(50)
            space.setBounds(b)
            si = ob.SpaceInformation(space)
            si.setStateValidityChecker(lambda s: True)
            si.setStateValidityCheckingResolution(max(0.05 / space.getMaximumExtent(), 1e-6))
            si.setup()
            path = og.PathGeometric(si)
            for _ in range(int(rng.integers(2, 8))):
                st = space.allocState()
                if kind == "se2":
                    st.setXY(*rng.uniform(-40, 40, 2))
                    st.setYaw(rng.uniform(-math.pi, math.pi))
                else:
                    st[0], st[1] = rng.uniform(-40, 40, 2)
                path.append(st)
            ours = interpolated_poses(space, og.PathGeometric(path), ob, og)
            ref_path = og.PathGeometric(path)
            ref_path.interpolate()
            ref = np.array([[s.getX(), s.getY(), s.getYaw()] if kind == "se2" else [s[0], s[1], np.nan]
                            for s in ref_path.getStates()])
            assert ours.shape == ref.shape
            assert np.array_equal(ours, ref, equal_nan=True)
