"""Baselines that need no training and run through the same evaluation path as trained models."""
from mtp.baselines.kinematic import ConstantVelocity, CTRA

__all__ = ["CTRA", "ConstantVelocity"]
