"""The browser monitor: watch a run's sources, listen to them and tune parameters while the graph runs.

``flowears run GRAPH --monitor [HOST:]PORT`` serves the page from the run itself (:mod:`.server`), fed by
a :class:`~flowears.monitor.hub.RunHub` that the scheduler calls between batches (its
:class:`~flowears.scheduler.RunObserver`); ``flowears monitor OUT`` serves the same page over a finished
run folder (:mod:`.replay`).  Overlay files (:mod:`.overlay`) carry tuned values to the next run.  Every
asset is in ``static/``: the page works without internet.  docs/monitor.md describes the page, the
protocol and the measured cost.

Nothing is imported here: ``flowears`` builds its command line from :mod:`.cli`, which must stay light.
"""
