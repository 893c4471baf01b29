"""Scoring recordings (per-joint RMS, bound metrics) and their figures."""
