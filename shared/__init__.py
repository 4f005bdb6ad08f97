"""radswarm shared code: wire schema, key layout, mesh runtime and pure algorithms used by every service."""
