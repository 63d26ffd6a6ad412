"""
Engineering studies offline: batches of shifts (sweeps, Monte Carlo) and the studies.

:mod:`synchro_ros.studies.batch_runs` is pure (numpy and the model); the study modules
import matplotlib only when they draw.
"""
