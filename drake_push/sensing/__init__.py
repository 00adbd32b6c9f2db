"""Sensors and the descriptor that turns their data into the CPM input."""
