"""Ground station: recorder, mission products, dashboard."""
