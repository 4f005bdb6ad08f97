"""Rate maps from measurements and contour geometry, for the ground station and the simulator."""
