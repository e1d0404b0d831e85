"""Closed-loop simulation of the TMS: pallet tasks, assignment, disturbances, safety monitor.

>>> from traffic_opt.sim import mission_layout, make_tasks, Simulation
>>> layout = mission_layout(n_homes=10, n_aisles=10)
>>> result = Simulation(layout, make_tasks(layout, 10, seed=0), n_agvs=4).run()
>>> result.mission_time_s, result.monitor.collisions

Modules: :mod:`.tasks` (tasks, layout, the nearest-idle assigner), :mod:`.disturbances`
(seeded slow-downs and stops), :mod:`.monitor` (collisions, deadlocks), :mod:`.simulation`
(the loop, and the safety argument between ticks), :mod:`.vehicle` (a physical vehicle
that follows a plan within a_max/j_max), :mod:`.zonelog` (the conflict zones of
the plan in force, tick by tick), :mod:`.results` (what a run returns), :mod:`.clocks`
(the plan clocks' zone sequencing), :mod:`.outputs` (the rounding of the CSV files),
:mod:`.animation` (GIF).
"""

from .disturbances import Disturbance, Disturbances, random_disturbances
from .monitor import Collision, Deadlock, MonitorReport, SafetyMonitor
from .simulation import POSITION_COLUMNS, SimConfig, SimResult, Simulation, TaskRecord
from .tasks import (
    IdleVehicle,
    MissionLayout,
    NearestIdleAssigner,
    Task,
    make_tasks,
    mission_layout,
    task_itinerary,
)
from .vehicle import PhysicalVehicle, VehicleLimits
from .zonelog import TickZones

__all__ = [
    "POSITION_COLUMNS",
    "Collision",
    "Deadlock",
    "Disturbance",
    "Disturbances",
    "IdleVehicle",
    "MissionLayout",
    "MonitorReport",
    "NearestIdleAssigner",
    "PhysicalVehicle",
    "SafetyMonitor",
    "SimConfig",
    "SimResult",
    "Simulation",
    "Task",
    "TaskRecord",
    "TickZones",
    "VehicleLimits",
    "make_tasks",
    "mission_layout",
    "random_disturbances",
    "task_itinerary",
]
