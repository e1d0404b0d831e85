"""A vehicle within ``ARRIVED_M`` of its itinerary's end has arrived.

The TMS leaves such a vehicle out of its ticks (it has nowhere to go). Before, the simulation
counted a vehicle as arrived only when it stepped past its plan's end time, so a physical
vehicle that came to rest a micrometre short of its goal before that time was never stepped
again, never arrived, and the run ended without a mission time (found on
``warehouse_jam(30, shift=13)``).
"""

import math

from traffic_opt.geometry import Roadmap, segment_route, shortest_route
from traffic_opt.sim import SimConfig, Simulation
from traffic_opt.tms import ARRIVED_M, TMS, Itinerary


def _line():
    doc = {
        "format": "traffic_opt.map/1",
        "nodes": [{"id": "a", "x": 0, "y": 0, "theta": 0},
                  {"id": "b", "x": 10, "y": 0, "theta": 0},
                  {"id": "c", "x": 0, "y": 5, "theta": 0},
                  {"id": "d", "x": 10, "y": 5, "theta": 0}],
        "lanes": [{"id": "ab", "from": "a", "to": "b", "shape": "polyline",
                   "points": [[0, 0], [10, 0]]},
                  {"id": "cd", "from": "c", "to": "d", "shape": "polyline",
                   "points": [[0, 5], [10, 5]]}],
    }
    return Roadmap.from_json(doc)


def test_a_vehicle_a_micrometre_short_of_its_end_arrives():
    rm = _line()
    short = Itinerary((segment_route(rm, shortest_route(rm, "a", "b")),),
                      start_m=10.0 - ARRIVED_M / 2)
    assert short.arrived(short.start_m) and not short.arrived(10.0 - 2 * ARRIVED_M)
    other = Itinerary((segment_route(rm, shortest_route(rm, "c", "d")),))
    result = Simulation.from_itineraries(
        rm, {"short": short, "other": other}, tms=TMS(rm), config=SimConfig(t_max_s=60.0)
    ).run()
    arrived = {vid: t for t, vid, kind, _ in result.events if kind == "arrived"}
    assert arrived["short"] == 0.0  # at the first tick
    # the other drives 10 m from rest within 1 m/s: it cannot arrive before 10 s
    assert 10.0 <= arrived["other"] < 30.0
    assert math.isfinite(result.mission_time_s)
