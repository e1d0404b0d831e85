import matplotlib
import pytest

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def wh():
    """A small warehouse (6 aisles, 4 gates): its roadmap and ``seg(a, b)``, the segmented
    shortest route between two nodes (TMS tests)."""
    from traffic_opt.geometry import build_warehouse, segment_route, shortest_route

    rm = build_warehouse(n_aisles=6, n_gates=4).roadmap

    def seg(a, b):
        return segment_route(rm, shortest_route(rm, a, b))

    return rm, seg
