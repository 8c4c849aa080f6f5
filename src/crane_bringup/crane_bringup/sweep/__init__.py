"""``./crane sweep``: thousands of batch moves across controllers, alphas and crane values."""
