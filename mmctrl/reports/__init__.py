"""Documents and figures from runs: the claims a scenario makes, parsed and judged
(``claims``), one report as a list of blocks rendered to Markdown and HTML
(``document``), the figures (``figure_list``, their names and captions; ``plotting``,
``palette``; ``figure_worker``, the process a command draws them in), the comparison report
(``report``) and the plants side by side (``plants_report``). It reads logs and metrics
and never drives a simulation; it may import the stages below it (up to ``sim``), never
``studies`` or ``cli``; matplotlib is imported inside the functions that plot.
"""
