"""Material failure: the damage field D in [0, 1] and what it does to the stress.

Models (ids and parameter slots in :mod:`impactsph.materials.table`; the deck
key is a material's ``failure`` table, INTERFACE.md section 7):

- ``spall`` (:mod:`.spall`; also the older key ``spall_strength``): D <- 1
  where p < -strength, for good.
- ``johnson_cook`` (:mod:`.johnson_cook`; Johnson & Cook 1985): D grows by
  d eps_p / eps_f(sigma*, eps_dot_p*, T*) and the particle fails at D = 1.

What damage does (:mod:`.damage`), for every model: a fully failed particle
(D >= 1) carries no tension (p >= 0) and no deviatoric stress (S = 0, dS = 0,
in the state); a partly damaged one (0 < D < 1) has its tension (negative p)
and the deviatoric stress that enters the momentum and energy equations
scaled by (1 - D) (the state keeps the undamaged S, which the Jaumann rate
and the yield surface act on); Monaghan's artificial stress acts only
between intact particles (D = 0 on both sides, in ``physics.rates``).

The solver (``engine.Solver``) only calls :func:`update_damage`,
:func:`damaged_pressure` and the two deviator helpers in this order.
"""

from ..materials.table import FAILURE_JOHNSON_COOK, FAILURE_NONE, FAILURE_SPALL
from .damage import damaged_deviator, damaged_pressure, zero_rows_where_failed
from .johnson_cook import accumulate_johnson_cook, johnson_cook_failure_strain
from .spall import update_spall

__all__ = [
    "FailureModels",
    "update_damage",
    "damaged_pressure",
    "damaged_deviator",
    "zero_rows_where_failed",
    "accumulate_johnson_cook",
    "johnson_cook_failure_strain",
    "update_spall",
]


class FailureModels:
    """Which failure models a material table uses (decided once per run)."""

    def __init__(self, table):
        ftype = table.failure_type
        self.table = table
        self.any = bool(ftype.size and (ftype != FAILURE_NONE).any())
        self.spall = bool((ftype == FAILURE_SPALL).any())
        self.johnson_cook = bool((ftype == FAILURE_JOHNSON_COOK).any())
        #: models whose damage takes values strictly between 0 and 1
        self.partial = self.johnson_cook


def update_damage(models: FailureModels, material, p, S, plastic_strain_increment,
                  plastic_strain_rate, temperature, damage) -> None:
    """Advance ``damage`` (N,) in place at the end of a step.

    p (N,) [Pa] before any damage cut; S (N, 6) [Pa] the undamaged deviatoric
    stress after the plastic correction; plastic_strain_increment (N,) this
    step's d eps_p; plastic_strain_rate (N,) [1/s]; temperature (N,) [K].
    The last three may be None without a strength model (no Johnson-Cook then)."""
    tab = models.table
    if models.spall:
        update_spall(material, tab.spall_strength, p, damage)
    if models.johnson_cook:
        accumulate_johnson_cook(material, tab.failure_type, tab.failure_params, tab.strength_type,
                                tab.strength_params, p, S, plastic_strain_increment,
                                plastic_strain_rate, temperature, damage)
