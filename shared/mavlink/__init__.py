"""MAVLink for radswarm: the codec, time sync, navigation state and the autopilot link."""
