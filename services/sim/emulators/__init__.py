"""Emulated devices the simulator's world plugs in: the GR1 and the eMorpho."""
