"""``orchardnav node``: the navigator on a vehicle (ROS 2 over DDS, receivers, CAN).

Modules: :mod:`config` (node.toml), :mod:`watchdog` (who may move the tracks, a pure
state machine), :mod:`app` (the loop), :mod:`recorder` (streaming MCAP), :mod:`status`,
:mod:`transports` (nmea_stream, gpsd, dds, can_bus). See docs/vehicle.md.
"""
