"""CLYC gamma-neutron service on a Bridgeport eMorpho: list mode and pulse-shape discrimination.

Entry points for the service (see docs/clyc.md):
- `driver.EmorphoDriver(port, recorder=...)`: registers, identity, statistics,
  `read_buffer(timeout_s)` → raw 2048-byte list-mode buffers.
- `stream.ClycStream`: raw buffers → windows of n/γ counts, live time, gamma spectrum.
- `analysis.analyze`: a whole capture, two passes (`radswarm psd analyze`).
- `emulator.PtyEmorpho`: the same device on a pty, rates set at run time.
"""
