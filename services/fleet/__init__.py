"""Running a fleet: the laptop demo and fleet files, as separate processes over Zenoh."""
