"""Markdown tables from the JSON lines of ``benchmarks/run_all.sh``.

    python benchmarks/report.py OUT_DIR > tables.md

Reads OUT_DIR/{throughput,neighbor_search,neighbor_search_auto,mpi_scaling,peers}.jsonl
(any may be missing) and prints the tables of docs/performance.md
(neighbor_search_auto.jsonl: ``benchmarks/neighbor_search_sweep.sh``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _lines(path: Path) -> list[dict]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if line.startswith("{"):
            out.append(json.loads(line))
    return out


def _g(v, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def throughput(rows: list[dict]) -> None:
    print("| case | dim | particles | neighbors/particle | particle-steps/s | search | physics | "
          "other | builds/step | memory/particle | top kernels (ms/step) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for d in rows:
        if "error" in d:
            continue
        tot = d["seconds_total"]
        top = ""
        prof = d.get("profile")
        if prof:
            items = [(k, v["ms_per_step"]) for k, v in prof.items()
                     if isinstance(v, dict) and "ms_per_step" in v
                     and not k.startswith("Solver.")]
            items.sort(key=lambda kv: -kv[1])
            top = ", ".join(f"{k} {v:.1f}" for k, v in items[:3])
        print(f"| {d['case']} | {d['dim']} | {d['n']:,} | {d['interacting_neighbors_per_particle']:.0f} | "
              f"{d['particle_steps_per_second']:.3g} | {d['seconds_neighbors'] / tot:.0%} | "
              f"{d['seconds_physics'] / tot:.0%} | {d['seconds_other'] / tot:.0%} | "
              f"{d['neighbor_builds'] / d['steps']:.2f} | {d['bytes_per_particle'] / 1024:.1f} KiB | {top} |")


def neighbor_search(rows: list[dict]) -> None:
    by = {}
    for d in rows:
        if "method" not in d:
            continue
        key = (d.get("layout", "gradient"), d["dim"], d["n"], d["h_spread"])
        by.setdefault(key, {})[d["method"]] = d
    print("| layout | dim | N | h spread | amr build + pairs [s] | amr update [s] | uniform [s] | cKDTree [s] | "
          "amr / uniform | amr / cKDTree | C/N amr | C/N uniform | neighbors/N | M (amr leaves) | levels |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (layout, dim, n, s), m in sorted(by.items(), key=lambda kv: (kv[0][0] != "gradient",) + kv[0]):
        a, u, k = m.get("amr", {}), m.get("uniform", {}), m.get("ckdtree", {})
        ta, tu, tk = a.get("total_seconds"), u.get("total_seconds"), k.get("total_seconds")
        ratio_u = ta / tu if (ta and tu) else None
        ratio_k = ta / tk if (ta and tk) else None
        note_k = "" if tk else " (skipped)"
        print(f"| {layout} | {dim} | {n:,} | {s:g} | {_g(ta)} | {_g(a.get('update_seconds'))} | {_g(tu)} | "
              f"{_g(tk)}{note_k} | {_g(ratio_u, 2)} | {_g(ratio_k, 2)} | "
              f"{_g(a.get('candidates_per_particle'))} | {_g(u.get('candidates_per_particle'))} | "
              f"{_g(a.get('neighbors_per_particle'))} | {_g(a.get('cells'))} | {_g(a.get('levels'))} |")


def mpi(rows: list[dict]) -> None:
    print("| config (ranks x threads) | particles | seconds (timed steps) | CPU seconds | halo fraction | load |")
    print("|---|---|---|---|---|---|")
    for d in rows:
        if d.get("benchmark") == "mpi_scaling" and "seconds" in d:
            print(f"| {d['config']} | {d['n']:,} | {d['seconds']:.3f} | {d.get('cpu_seconds', 0):.2f} | "
                  f"{_g(d.get('halo_fraction'))} | {_g(d.get('load_average_1min'))} |")
    for d in rows:
        if d.get("benchmark") == "mpi_scaling_summary":
            print()
            print(f"Best of {d['repeat']}: efficiency of {d['ranks']} ranks x 1 thread against 1 x 1: "
                  f"**{d['efficiency_ranks_vs_1x1']:.1%}** (speed-up {d['speedup_ranks_vs_1x1']:.2f}); "
                  f"1 rank x {d['ranks']} threads: {d['efficiency_threads_vs_1x1']:.1%}; ranks / threads "
                  f"speed {d['ranks_over_threads_speed']:.2f}; CPU-time efficiency "
                  f"{d['cpu_efficiency_ranks_vs_1x1']:.1%}; halo fraction {d['halo_fraction']:.3f}.")


def peers(rows: list[dict]) -> None:
    print("| code | problem | threads | OMP wait policy | particles | particle-steps/s (wall) | "
          "per CPU-second |")
    print("|---|---|---|---|---|---|---|")
    for d in rows:
        if "error" in d:
            continue
        if d.get("benchmark") == "step_throughput":
            code, prob = "impactsph", d.get("label", d["case"])
            pol = "default" if "default" in prob else "PASSIVE"
            prob = prob.split(" threads=")[0]
            thr = d["threads"]
            rate = d["particle_steps_per_second"]
            cpu = d["n"] * d["steps"] / d["cpu_seconds"] if d.get("cpu_seconds") else None
            n = d["n"]
        else:
            code, prob = "PySPH 1.0b2", d.get("example", "?").split(".")[-1]
            pol = d.get("omp_wait_policy", "-")
            thr = d.get("threads", "-")
            rate = d.get("particle_steps_per_second")
            cpu = d.get("particle_steps_per_cpu_second")
            n = d.get("n", d.get("particles"))
        print(f"| {code} | {prob} | {thr} | {pol} | {_g(n)} | {_g(rate)} | {_g(cpu)} |")


def default_search(rows: list[dict]) -> None:
    """benchmarks/neighbor_search_sweep.sh: the default (auto) against the best method."""
    print("| layout | dim | N | h spread | auto [s] | chosen | amr [s] | amr_loose [s] | uniform [s] | "
          "auto / best | C/N auto | neighbors/N | C/N / neighbors |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    groups: dict = {}
    for d in rows:
        groups.setdefault((d["layout"], d["dim"], d["n"], d["h_spread"]), {})[d["method"]] = d
    for (layout, dim, n, spread), g in groups.items():
        if "auto" not in g:
            continue
        # per build as a run uses them: amr's incremental update, the others' builds
        t = {m: (g[m].get("update_seconds") if m == "amr" else g[m].get("total_seconds"))
             for m in ("auto", "amr", "amr_loose", "uniform") if m in g and not g[m].get("skipped")}
        best = min(v for m, v in t.items() if m != "auto")
        a = g["auto"]
        nb_ = a["neighbors_per_particle"]
        print(f"| {layout} | {dim} | {n:,} | {_g(spread)} | {_g(t['auto'])} | {a['chosen']} | "
              f"{_g(t.get('amr'))} | {_g(t.get('amr_loose'))} | {_g(t.get('uniform'))} | "
              f"{t['auto'] / best:.2f} | {_g(a['candidates_per_particle'])} | {_g(nb_)} | "
              f"{a['candidates_per_particle'] / nb_:.1f} |")


def main(argv=None) -> int:
    out = Path((argv or sys.argv[1:])[0])
    for title, fn, name in (("Step throughput", throughput, "throughput"),
                            ("Neighbor search", neighbor_search, "neighbor_search"),
                            ("The default search", default_search, "neighbor_search_auto"),
                            ("MPI strong scaling", mpi, "mpi_scaling"),
                            ("PySPH beside impactsph", peers, "peers")):
        rows = _lines(out / f"{name}.jsonl")
        if rows:
            print(f"### {title}\n")
            fn(rows)
            print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
