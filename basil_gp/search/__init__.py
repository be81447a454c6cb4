"""The search: variation operators, the MAP-Elites archive, descriptors, fitness
evaluation, the DEAP toolbox, the algorithms and the value-guided edits.

It builds on the language and the engine, never on the application above it.
"""
