"""radswarm shared code: wire schema, key layout, mesh runtime and pure algorithms.

Used by every service; imports no service.
"""
