"""Topic names, QoS profiles and message conversions shared by the beam packages."""
