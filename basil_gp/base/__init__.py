"""The base layer: errors, task profiles, atomic files and small checks.

It imports nothing else of basil-gp; every other layer may import it.
"""
