"""Mock MAVLink autopilots that speak real MAVLink over real sockets.

- `mission_server.MissionServer`: the vehicle side of the mission protocol (MISSION, FENCE,
  RALLY) as a state machine with time passed in; ArduPilot and PX4 flavours.
- `vehicle.Vehicle`: one simulated copter (heartbeat, commands, flight, telemetry), also
  without I/O, driven by a wall clock and a simulation clock.
- `link`: TCP and UDP servers, MAVLink 2 signing and seeded link faults.
- `fleet.Fleet`: many vehicles in one process; `cli.main` is `gcs sitl`.

Nothing here imports `mavlink_bridge`: the mock and the bridge share only bytes on a socket.
"""
