"""Simulation: radiation fields, sensor and vehicle models, autopilot and device emulators."""
