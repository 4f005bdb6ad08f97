"""Device protocols (pure codecs, transports), shared by the sensor services and emulators."""
