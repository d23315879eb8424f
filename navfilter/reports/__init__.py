"""Reports: evaluation and identification results written as tables, Markdown, JSON and figures.

The computation is the core's (navfilter.core.evaluation, navfilter.core.sysid); this package reads the
logs it needs, writes the files and draws. matplotlib is imported only here, and only inside the
functions that draw, so a command that draws nothing does not load it.
"""
