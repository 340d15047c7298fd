"""Post-processing of run directories.

- :mod:`impactsph.analysis.debris`: debris-cloud measurements of projectile-on-plate
  runs (leading edge, radial extent, back-spray, residual fragment, cones,
  momentum check) and the annotated side-view pictures
  (:mod:`~impactsph.analysis.debris_plot`; the impact geometry in
  :mod:`~impactsph.analysis.geometry`).
- :mod:`impactsph.analysis.fragments`: fragments of a snapshot (connected
  pieces of intact material), their masses, velocities and N(>m).
"""

from .debris import DebrisOptions, analyse_run, analyse_snapshot, impact_geometry, write_report

__all__ = ["DebrisOptions", "analyse_run", "analyse_snapshot", "impact_geometry", "write_report"]
