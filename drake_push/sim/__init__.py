"""Simulation stage: the world (plant, floor, objects, friction) and the omnidirectional base."""
