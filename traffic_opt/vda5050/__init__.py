"""VDA 5050 2.1 master control for the TMS: orders from plans, states back, over MQTT.

VDA 5050 is the JSON-over-MQTT interface between fleet managers and AGVs (order,
instantActions, state, connection, visualization). This package makes traffic_opt a master
control: it writes a plan as orders whose *released base* carries the plan's timing
(:mod:`.orders`), projects the vehicles' states back onto their paths for the TMS
(:mod:`.state`), runs the loop over a broker (:mod:`.master`), and simulates VDA 5050
vehicles on the physical vehicle model (:mod:`.vehicle`).

Modules: :mod:`.schema` (the vendored 2.1.0 schemas, MIT, and their validators),
:mod:`.route` (a path as nodes and edges, and the projection back), :mod:`.orders` (order
messages, release gates), :mod:`.export` (a plan's orders as files), :mod:`.state` (state →
:class:`~traffic_opt.tms.VehicleState`), :mod:`.master` (the master-control loop),
:mod:`.vehicle` (simulated vehicles and the fleet runner). The master's TMS is a plain
:class:`~traffic_opt.tms.TMS`; its ``clearance_time_s`` is the release allowance.
See docs/vda5050.md for the mapping, what it loses, and measured figures.
"""

from .export import plan_orders, write_export
from .master import MasterControl
from .orders import Gate, OrderSettings, order_message, release_gates
from .route import Route, floor_speed
from .schema import VERSION, light_schema, schema, strict_schema, validate
from .state import StateProjector
from .vehicle import Fleet, SimulatedVehicle

__all__ = [
    "VERSION",
    "Fleet",
    "Gate",
    "MasterControl",
    "OrderSettings",
    "Route",
    "SimulatedVehicle",
    "StateProjector",
    "floor_speed",
    "light_schema",
    "order_message",
    "plan_orders",
    "release_gates",
    "schema",
    "strict_schema",
    "validate",
    "write_export",
]
