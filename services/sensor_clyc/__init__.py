"""CLYC gamma-neutron service on a Bridgeport eMorpho: list mode and pulse-shape discrimination."""
