"""Zenoh session profiles, the asyncio service runtime and the typed codec."""
