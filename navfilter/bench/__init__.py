"""Benchmarks that print figures (`navfilter bench ...`, `navfilter bench-service`): accuracy, outages and speed
(accuracy.py), identification (identify.py), the real logs (real_logs.py), the ESSO model-ship trials
(real_trials.py) and the daemon's soak (service.py). Nothing here asserts; the tests hold the behaviour."""
