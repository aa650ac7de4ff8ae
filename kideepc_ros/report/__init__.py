"""Reporting: a run's figures from bags, comparison tables and the paper's plots.

- :mod:`.analysis`    bags -> :class:`~kideepc_ros.core.trace.Trace` (diagnostics or raw topics)
- :mod:`.comparison`  runs side by side with the paper's figures (markdown and JSON)
- :mod:`.environment` the machine, its BLAS and the versions a benchmark ran with
- :mod:`.markdown`    the markdown table writer every table goes through
- :mod:`.plots`       Fig. 1 (tracking) and Fig. 2 (inputs) from traces
"""
