"""Isotope identification from fitted peaks against the packaged line table.

For every nuclide, lines inside the usable energy range get an expected relative response
r = intensity × efficiency(E) (the detector preset's curve; x-rays × 0.3). A fitted peak
within half a FWHM plus the calibration error of a line is a match. The modules, by job:

- ``table``: the lines prepared per detector setup (response, windows, Currie geometry);
- ``labels``: escape, Compton-edge, backscatter, sum and environmental peaks;
- ``scoring``: matching, and a hypothesis' activity scale and confidence;
- ``missed``: the response a hypothesis predicts where no peak was fitted;
- ``norm``: the ambient background chains fitted jointly, claimed first;
- ``claims``: the other hypotheses ranked and claiming their area in turn;
- ``ties``: what the spectrum cannot tell apart (ties, the positron-emitter group);
- ``rules``: every rule's number, with its reason;
- ``core``: ``identify``, the steps in order.
"""

from shared.spectra.identify.core import identify
from shared.spectra.identify.result import Identification, NuclideMatch

__all__ = ["Identification", "NuclideMatch", "identify"]
