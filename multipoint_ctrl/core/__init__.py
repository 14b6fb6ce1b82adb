"""The maths of multi-point compliance control on plain arrays: numpy and scipy only."""
