"""Pure swarm logic shared by the brain and the fast simulator (no I/O, no clock)."""
