"""Fleet brain and per-UAS agent: gradient estimation, heading PID, spin, formation, setpoints."""
