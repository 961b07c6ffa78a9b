"""`bee-gcs fly`: one flight of a swarm, in rooms named for what they hold.

- `run`: the composition root (`fly`): the flight's one TaskGroup, signals, supervision.
- `context`: `Flight`, the state the phases share, and `Member`, one vehicle's place.
- `phases`: connect, preflight, take-off, return; `survey`: the planning loop.
- `failsafes`: the pure failsafe policy; `actions`: rejoin, home, disarm, last resort.
- `operator`: applies the operator's (MQTT) commands; `views`: display rows, MQTT state.
- `outputs`: tlog clock marker, outcome, metrics.json, heat map, GeoJSON.
- `sitl`: `--sitl`, the stub started through `sitl_stub.process`.
"""

from bee_gcs.flight.context import FlyOptions
from bee_gcs.flight.outputs import FLIGHT_FILES, FlightOutcome, VehicleOutcome
from bee_gcs.flight.run import fly

__all__ = ["FLIGHT_FILES", "FlightOutcome", "FlyOptions", "VehicleOutcome", "fly"]
