"""
The drive simulated in one process: the closed loop, its scenarios, metrics and studies.

:mod:`.closed_loop` runs plant, estimator and cascade as one compiled loop (one run or a batch;
``imdrive-sim``); :mod:`.scenario` is a run's description (the YAML files of
``config/scenarios``); :mod:`.metrics` the figures of a run; :mod:`.robustness` the study of
many estimators over scenarios and mismatched plants; :mod:`.fault_sim` runs the nodes' loop
rules (:mod:`..protocol`) offline, faults included (``imdrive-sim --faults``).
"""
