"""Transmission control unit for a two-speed clutchless EV AMT with a spring-based synchronizer.

Talks to the rest of the vehicle only over CAN, through the contract in ``dbc/``.
"""
