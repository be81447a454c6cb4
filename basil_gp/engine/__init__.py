"""Batched, Gymnasium-exact evaluation of rule-list policies."""
