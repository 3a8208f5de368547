"""Simulated rest of the vehicle: EV powertrain, two-speed AMT and its synchronizers.

Speaks the same DBC as the TCU, so a real ECU can take the place of any of its nodes.
"""
