"""Co-simulation harness: the TCU service and the plant service in one process.

The two sides still meet only through CAN frames on python-can's in-process ``virtual`` bus
(or, for :mod:`cosim.offline`, through the plain I/O types without a bus, as the reference
the bus runs are compared against). This package is the only place that imports both
``tcu`` and ``plant_sim``.
"""
