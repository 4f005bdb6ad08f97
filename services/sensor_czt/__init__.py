"""Kromek GR1 CZT spectrometer service: HID driver, emulator, spectrum streaming."""
