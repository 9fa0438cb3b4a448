"""The vehicle edge: the simulated autopilot (``sim``) and, later, the MAVSDK driver."""
