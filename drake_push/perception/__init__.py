"""Perception: datasets of sensor descriptors labelled with the true contact, and the models that
estimate the contact from them."""
