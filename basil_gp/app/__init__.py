"""The application: the ``basil`` command line, run settings, the run loop, its
checkpoints and artefacts, and the ways of looking at a policy (explain, plots, render).

Nothing below this layer imports it.
"""
