"""Hypothesis strategies shared by the property tests."""

import numpy as np
from hypothesis import strategies as st

from traffic_opt.synthetic import crossing_lanes


@st.composite
def crossing_problems(draw, min_vehicles: int = 1, max_vehicles: int = 8, extra_segments=15):
    """Random crossing-lane problems whose paths are long enough for their lane grid."""
    n = draw(st.integers(min_vehicles, max_vehicles))
    lanes = max((n + 1) // 2, 1)
    spacing = draw(st.floats(2.0, 5.0))
    seg = draw(st.floats(0.5, 2.0))
    # crossing_lanes needs room for the grid plus a zone half-width and a segment at each end
    need = int(np.ceil(((lanes - 1) * spacing + 2 * (1.3 + seg)) / seg)) + 1
    return crossing_lanes(
        n,
        n_segments=draw(st.integers(need, need + extra_segments)),
        segment_length_m=seg,
        lane_spacing_m=spacing,
        v_min_mps=draw(st.floats(0.01, 0.3)),
        v_max_mps=draw(st.floats(0.5, 2.0)),
        release_spread_s=draw(st.floats(0.0, 8.0)),
        seed=draw(st.integers(0, 10_000)),
    )
