"""Point-source localization from geotagged counts: pure maximum likelihood, no I/O, no clock.

Public API (docs/localization.md): `Measurements`, `Channel`, `EstimatorConfig`,
`estimate_sources` → `Estimate` of `SourceEstimate`s; activity and dose in
`shared.localization.activity`, air data in `shared.localization.air`.
"""

from shared.localization.estimate import (
    Estimate,
    EstimatorConfig,
    MeasurementError,
    Measurements,
    SourceEstimate,
    estimate_sources,
)
from shared.localization.model import Channel
from shared.localization.uncertainty import Ellipse

__all__ = [
    "Channel",
    "Ellipse",
    "Estimate",
    "EstimatorConfig",
    "MeasurementError",
    "Measurements",
    "SourceEstimate",
    "estimate_sources",
]
