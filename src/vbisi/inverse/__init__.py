"""Identification: objectives (plain, compiled, Kalman), noise, intervals, the optimizer."""
