"""CLYC gamma-neutron service on a Bridgeport eMorpho: list mode and pulse-shape discrimination.

Entry points (see docs/clyc.md):
- `service`: `radswarm sensor clyc` (flags, logging, device source, `serve` + `HotSwap`).
- `sensor.EmorphoSensor(ClycServiceConfig(...))`: the hot-swap `SensorDriver`.
- `pipeline.ClycPipeline`: one plug session's pure data path (chunks → message contents).
- `acquisition.Acquisition`: the reader thread that owns the driver for a session.
- `driver.EmorphoDriver(port, recorder=...)`: registers, identity, statistics,
  `read_buffer(timeout_s)` → raw 2048-byte list-mode buffers.
- `stream.ClycStream`: raw buffers → windows of n/γ counts, live time, gamma spectrum.
- `analysis.analyze`: a whole capture, two passes (`radswarm psd analyze`).
- `emulator.PtyEmorpho`: the same device on a pty, rates set at run time.
"""
