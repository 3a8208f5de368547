"""Studies on the plant and on TCU and plant together: the paper's experiments (Tables 2-6 and
10), calibration of the plant to measured tables, the trend search, the robust tuning of the
shift-force strategies, the shift grid and the soak; with the results store that makes a sweep
resumable and the runner that spreads it over processes or a Dask cluster.

Above ``tcu``, ``plant_sim`` and ``cosim``; nothing below imports it.
"""
