"""The particle state: a structure of arrays (one numpy array per field).

Shapes use N particles and the run's dimension ``dim`` (1, 2 or 3):

======================  =========  ==========================================
field                   shape      meaning [unit]
======================  =========  ==========================================
x                       (N, dim)   position [m]
v                       (N, dim)   velocity [m/s]
mass                    (N,)       mass [kg] (per m in 2D, per m^2 in 1D)
rho                     (N,)       density [kg/m^3]
e                       (N,)       specific internal energy [J/kg]; for JWL
                                   explosives it includes the unreleased
                                   chemical energy e0
h                       (N,)       smoothing length [m]
p, c                    (N,)       pressure [Pa], sound speed [m/s]
S                       (N, 6)     deviatoric stress [Pa]: xx yy zz xy yz zx
plastic_strain          (N,)       equivalent plastic strain [-]
plastic_strain_rate     (N,)       its rate [1/s]
temperature             (N,)       [K]
burn_fraction           (N,)       programmed-burn fraction F in [0, 1]
light_time              (N,)       lighting time [s] (inf: never lit)
rho_ref, h_ref0         (N,)       reference density / smoothing length for
                                   variable h: h = h_ref0 (rho_ref/rho)^(1/dim);
                                   also the base of sph.h_min_factor /
                                   h_max_factor and sph.density_min_factor
spacing                 (N,)       initial particle spacing [m]
damage                  (N,)       material failure D in [0, 1]: 0 intact, 1 failed
                                   (spall: 0 or 1; johnson_cook: sum d eps_p / eps_f)
material, body          (N,) int32 material / body index
id                      (N,) int64 stable particle id
======================  =========  ==========================================

Rates of the last evaluation (kept for the kick-drift-kick integrator and in
checkpoints): ``dv`` (N, dim), ``drho`` (N,), ``de`` (N,), ``dS`` (N, 6),
``vxsph`` (N, dim), ``mu_max`` (N,) [m/s] (viscous signal for the time step).  Neighbor-list reference: ``x_build`` (N, dim),
``h_build`` (N,): the positions and smoothing lengths at the last build.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FLOAT_FIELDS_SCALAR = (
    "mass", "rho", "e", "h", "p", "c", "plastic_strain", "plastic_strain_rate",
    "temperature", "burn_fraction", "light_time", "rho_ref", "h_ref0", "spacing", "damage",
    "drho", "de", "h_build", "mu_max",
)
FLOAT_FIELDS_VECTOR = ("x", "v", "dv", "vxsph", "x_build")
FLOAT_FIELDS_TENSOR = ("S", "dS")
INT_FIELDS = {"material": np.int32, "body": np.int32, "id": np.int64}
ALL_FIELDS = FLOAT_FIELDS_SCALAR + FLOAT_FIELDS_VECTOR + FLOAT_FIELDS_TENSOR + tuple(INT_FIELDS)


@dataclass
class State:
    """All per-particle arrays of a run plus the scalar clock."""

    dim: int
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    time: float = 0.0
    step: int = 0

    @classmethod
    def empty(cls, n: int, dim: int) -> State:
        arrays: dict[str, np.ndarray] = {}
        for name in FLOAT_FIELDS_SCALAR:
            arrays[name] = np.zeros(n)
        for name in FLOAT_FIELDS_VECTOR:
            arrays[name] = np.zeros((n, dim))
        for name in FLOAT_FIELDS_TENSOR:
            arrays[name] = np.zeros((n, 6))
        for name, dtype in INT_FIELDS.items():
            arrays[name] = np.zeros(n, dtype)
        arrays["light_time"][:] = np.inf
        return cls(dim=dim, arrays=arrays)

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("arrays")
        if arrays is not None and name in arrays:
            return arrays[name]
        raise AttributeError(name)

    @property
    def n(self) -> int:
        return self.arrays["mass"].shape[0]

    def copy(self) -> State:
        return State(self.dim, {k: a.copy() for k, a in self.arrays.items()}, self.time, self.step)

    def permute(self, order: np.ndarray) -> None:
        """Reorder every particle array by ``order`` (N,) in place of the dict."""
        for k in self.arrays:
            self.arrays[k] = np.ascontiguousarray(self.arrays[k][order])

    @staticmethod
    def concatenate(states: list[State]) -> State:
        dim = states[0].dim
        arrays = {k: np.concatenate([s.arrays[k] for s in states]) for k in states[0].arrays}
        return State(dim, arrays, states[0].time, states[0].step)
