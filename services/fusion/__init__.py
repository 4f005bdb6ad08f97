"""Navigation sources (MAVLink, SBP), time alignment and geotagged measurements."""
