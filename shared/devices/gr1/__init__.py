"""Kromek GR1 (CZT): its report protocol and the HID transport it is read through."""
