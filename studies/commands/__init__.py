"""The studies' sub-commands of ``plant-sim`` (``experiment``, ``calibrate``, ``tune``) and
``tcu soak``."""
