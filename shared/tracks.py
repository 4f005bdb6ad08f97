"""Tracks: each member's positions on one time base, simulated or recorded (pure but the CSV).

Why one type: the simulator's true trajectories and the ground station's recorded fixes are
scored by the same metrics and written to the same `track.csv`, so both are a `Track`; a
simulation adds its controller log on top (`services.sim.runner.SimResult`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class Track:
    """Positions in local ENU (one row per time step, t = 0 included)."""

    t_s: np.ndarray  # (steps + 1,)
    members_m: np.ndarray  # (steps + 1, n, 2); NaN where a member is lost or has no fix
    ids: list[str]

    @property
    def centers_m(self) -> np.ndarray:
        """Mean of the positions of the members present."""
        return np.nanmean(self.members_m, axis=1)


def write_track(path: Path, track: Track) -> None:
    """`t_s,center_x_m,center_y_m,uas0_x_m,uas0_y_m,...`: one row per step."""
    header = ["t_s", "center_x_m", "center_y_m"]
    for u in track.ids:
        header += [f"{u}_x_m", f"{u}_y_m"]
    n = track.members_m.shape[1]
    table = np.column_stack(
        [track.t_s, track.centers_m, track.members_m.reshape(len(track.t_s), 2 * n)]
    )
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="", fmt="%.4f")
