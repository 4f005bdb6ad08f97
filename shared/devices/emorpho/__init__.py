"""Bridgeport eMorpho (CLYC): its serial protocol, list-mode buffers, event timeline and PSD."""
