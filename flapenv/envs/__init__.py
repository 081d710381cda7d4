"""Gymnasium environments around the models' Floquet-verified trim cycles."""

from .base import FlierEnv, FlierVectorEnv
from .disturbances import DiscreteGust, Turbulence
from .bird import BirdFlightEnv, BirdFlightVectorEnv
from .hawkmoth import HawkmothHoverEnv, HawkmothHoverVectorEnv

__all__ = ["FlierEnv", "FlierVectorEnv", "DiscreteGust", "Turbulence", "HawkmothHoverEnv", "HawkmothHoverVectorEnv",
           "BirdFlightEnv", "BirdFlightVectorEnv"]
