"""Strength models: hypoelastic Jaumann update, von Mises / Johnson-Cook plasticity.

Ids and parameter slots are in :mod:`impactsph.materials.table`.
"""

from .elastic import hel, jaumann_rate, longitudinal_wave_speed, shear_modulus, stress_rates
from .plasticity import (
    apply_plasticity,
    compute_temperature,
    radial_return,
    return_to_yield,
    temperature_from_energy,
    von_mises_equivalent,
    yield_stress,
)

__all__ = [
    "shear_modulus",
    "jaumann_rate",
    "stress_rates",
    "hel",
    "longitudinal_wave_speed",
    "yield_stress",
    "radial_return",
    "apply_plasticity",
    "return_to_yield",
    "compute_temperature",
    "temperature_from_energy",
    "von_mises_equivalent",
]
