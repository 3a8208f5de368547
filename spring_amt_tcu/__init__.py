"""The installed ``tcu`` and ``plant-sim`` commands (spring_amt_tcu/cli.py), the one module that
names every layer: the TCU's and the plant's own commands, the co-simulation's and the
studies'."""
