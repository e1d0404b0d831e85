"""A vehicle that holds (error, no state): it keeps its zones, the others go around it.

No broker here: the master control is fed hand-written states through :meth:`receive` and
stepped by hand; what it publishes is read from :attr:`MasterControl.sent`. The expected
gates follow from the zone table by hand: the vehicle that goes second waits at its zone
entry node until the first one reports its exit node.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.vda5050.test_master import state
from traffic_opt.tms import TMS, Itinerary
from traffic_opt.vda5050.master import MasterControl


@pytest.fixture
def crossing(wh):
    rm, seg = wh
    its = {"A": Itinerary((seg("g0", "a3.0"),)), "B": Itinerary((seg("g1", "a4.0"),))}
    master = MasterControl(TMS(rm), its)
    assert len(master.zones) >= 1
    return master, its


def feed(master, serial, header_id, t, **kw):
    msg = state(serial, header_id, **kw)
    assert master.receive(f"uagv/v2/traffic_opt/{serial}/state", json.dumps(msg).encode(), t)


def orders(master, serial):
    return [m for t, m in master.sent if t.endswith(f"/{serial}/order")]


def base_end(order):
    return max(n["sequenceId"] for n in order["nodes"] if n["released"]) // 2


def test_an_error_cancels_and_lets_the_other_through(crossing):
    master, its = crossing
    a, b, fa, _, fb, _ = master.zones[0].tolist()
    ids = master.ids
    for serial in ids:
        feed(master, serial, 0, 0.0, xy=its[serial].point(0.0))
    master.step(0.0, tick=True)
    ends = {s: base_end(orders(master, s)[-1]) for s in ids}
    # exactly one of the two waits in front of zone 0
    waits = [s for s, i, f in ((ids[a], a, fa), (ids[b], b, fb)) if ends[s] <= f]
    assert len(waits) == 1
    second = waits[0]
    goer = ids[a] if second == ids[b] else ids[b]
    entry = fb if second == ids[b] else fa
    assert ends[second] <= entry
    # the one that goes first fails before the zone: the master cancels its order
    g_first = fa if goer == ids[a] else fb
    feed(master, goer, 1, 1.0, xy=its[goer].point(0.0))
    err = state(goer, 2, xy=its[goer].point(0.0))
    err["errors"] = [{"errorType": "motor", "errorLevel": "FATAL"}]
    assert master.receive(f"uagv/v2/traffic_opt/{goer}/state", json.dumps(err).encode(), 1.1)
    feed(master, second, 1, 1.1, xy=its[second].point(0.0))
    master.step(1.2, tick=True)
    cancels = [m for t, m in master.sent if t.endswith(f"/{goer}/instantActions")]
    assert [c["actions"][0]["actionType"] for c in cancels] == ["cancelOrder"]
    assert master.vehicles[goer].hold == "error: motor"
    # it reports the order cancelled, standing at node 0 (before its zone entry g_first)
    assert g_first > 0
    done = state(goer, 3, xy=its[goer].point(0.0), order_id=master.vehicles[goer].order_id)
    done["errors"] = err["errors"]
    assert master.receive(f"uagv/v2/traffic_opt/{goer}/state", json.dumps(done).encode(), 1.3)
    feed(
        master, second, 2, 1.3, xy=its[second].point(0.0), order_id=master.vehicles[second].order_id
    )
    master.step(1.4, tick=True)
    assert master.vehicles[goer].base_end == 0
    # the other one now goes first there: its base runs past the zone entry
    assert base_end(orders(master, second)[-1]) > entry
    # the failed one recovers: a new order, and it now waits for the other
    ok = state(goer, 4, xy=its[goer].point(0.0), order_id=master.vehicles[goer].order_id)
    assert master.receive(f"uagv/v2/traffic_opt/{goer}/state", json.dumps(ok).encode(), 1.5)
    master.step(1.6, tick=True)
    new = orders(master, goer)[-1]
    assert new["orderId"] == f"{goer}-order-2" and new["orderUpdateId"] == 0
    assert base_end(new) <= g_first


def test_no_state_for_too_long_holds_without_cancelling(crossing):
    master, its = crossing
    for serial in master.ids:
        feed(master, serial, 0, 0.0, xy=its[serial].point(0.0))
    master.step(0.0, tick=True)
    only = master.ids[1]
    feed(master, only, 1, 4.0, xy=its[only].point(0.0))
    master.step(4.0, tick=True)
    silent = master.ids[0]
    assert master.vehicles[silent].hold == "no state for 4.0 s"
    assert not [m for t, m in master.sent if t.endswith("/instantActions")]


def test_a_vehicle_not_heard_of_keeps_the_zone_at_its_start(crossing):
    """A zone that B's route starts inside (a row set by hand: A's segments 3-5, B's 0-2):
    B has sent nothing, so it stands at its start, in the zone; A must stop at node 3."""
    master, its = crossing
    a = master.ids.index("A")
    master.zones = np.array([[a, 1 - a, 3, 5, 0, 2]] if a == 0 else [[0, 1, 0, 2, 3, 5]])
    feed(master, "A", 0, 0.0, xy=its["A"].point(0.0))
    master.step(0.0, tick=True)
    assert base_end(orders(master, "A")[-1]) == 3
    assert master.vehicles["B"].hold == "no state for ever"
