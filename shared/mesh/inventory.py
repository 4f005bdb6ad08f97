"""What is alive on the mesh, from liveliness tokens: fleets, UAS, services, plugged sensors.

Pure: it takes the token keys (from a liveliness query) and builds the inventory, so the
grouping is tested without a mesh.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from shared.keys import UnknownKeyError, parse_key


@dataclass
class UasEntry:
    """One UAS: whether its agent is present, its services and its plugged sensors."""

    alive: bool = False
    services: set[str] = field(default_factory=set)
    sensors: set[str] = field(default_factory=set)


@dataclass
class FleetEntry:
    """One fleet: its UAS, its ground services and whether a brain leads."""

    uas: dict[str, UasEntry] = field(default_factory=dict)
    ground_services: set[str] = field(default_factory=set)
    leader: str = ""
    """The active brain replica's id (from its leader token), empty when none leads."""


@dataclass
class Inventory:
    fleets: dict[str, FleetEntry] = field(default_factory=dict)
    unknown: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        """One line per fleet, UAS, service and sensor, sorted, for `radswarm ls`."""
        out: list[str] = []
        for fleet_id in sorted(self.fleets):
            fleet = self.fleets[fleet_id]
            out.append(f"fleet   {fleet_id}" + (f"  leader {fleet.leader}" if fleet.leader else ""))
            out.extend(
                f"svc     {fleet_id}/ground/{name}" for name in sorted(fleet.ground_services)
            )
            for uas_id in sorted(fleet.uas):
                entry = fleet.uas[uas_id]
                out.append(f"uas     {fleet_id}/{uas_id}" + ("  alive" if entry.alive else ""))
                out.extend(f"svc     {fleet_id}/{uas_id}/{name}" for name in sorted(entry.services))
                out.extend(f"sensor  {fleet_id}/{uas_id}/{s}" for s in sorted(entry.sensors))
        out.extend(f"other   {key}" for key in sorted(self.unknown))
        return out

    def to_dict(self) -> dict[str, object]:
        return {
            "fleets": {
                fleet_id: {
                    "leader": fleet.leader or None,
                    "ground_services": sorted(fleet.ground_services),
                    "uas": {
                        uas_id: {
                            "alive": entry.alive,
                            "services": sorted(entry.services),
                            "sensors": sorted(entry.sensors),
                        }
                        for uas_id, entry in sorted(fleet.uas.items())
                    },
                }
                for fleet_id, fleet in sorted(self.fleets.items())
            },
            "other": sorted(self.unknown),
        }


def build_inventory(token_keys: list[str]) -> Inventory:
    """Group liveliness token keys by fleet and UAS; keys outside the layout go to `unknown`."""
    inventory = Inventory()
    for key in token_keys:
        try:
            parsed = parse_key(key)
        except UnknownKeyError:
            inventory.unknown.append(key)
            continue
        fleet = inventory.fleets.setdefault(parsed.fleet, FleetEntry())
        if parsed.kind == "ground_service":
            fleet.ground_services.add(parsed.service)
        elif parsed.kind == "swarm_leader":
            fleet.leader = parsed.service
        elif parsed.kind == "swarm_candidate":
            continue  # a replica's presence; its ground service token lists it already
        elif parsed.kind in ("uas_alive", "service", "sensor"):
            entry = fleet.uas.setdefault(parsed.uas, UasEntry())
            if parsed.kind == "uas_alive":
                entry.alive = True
            elif parsed.kind == "service":
                entry.services.add(parsed.service)
            else:
                entry.sensors.add(parsed.sensor)
        else:
            inventory.unknown.append(key)
    return inventory
