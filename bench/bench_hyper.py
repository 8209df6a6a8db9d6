"""The GP's learned hyperparameters (``estimation.hyperparameters = "marginal_likelihood"``)
against fixed ones: accuracy on Scenario 1 and on the terrain, and the cost on cc32's mission.

    /work/venv/bin/python bench/bench_hyper.py scenario1 [--seeds 10]
    /work/venv/bin/python bench/bench_hyper.py terrain [--seeds 3]
    /work/venv/bin/python bench/bench_hyper.py cost [--controllers lloyd ucb]
    /work/venv/bin/python bench/bench_hyper.py figure [--out docs/figures/hyper_scale.png]

- ``scenario1``: the preset (true kernel scale 0.04) with the fixed true scale, the fixed scale
  10x too large (0.4) and 10x too small (0.004), and the learned one started from each wrong
  scale; the final RMSE of the posterior mean over the free cells per seed, their means, and
  the ratios the issue asks for (learned / true fixed <= 1.2; wrong fixed / learned >= 2).
- ``terrain``: the ``terrain`` preset learned (from a length of a tenth of the domain) against
  a grid search of 8 fixed scales (lengths 0.02 to 0.3, ``scale = length^2``) with the
  sensor's noise variance; the final RMSE per seed and the ratio learned / best fixed.
- ``cost``: cc32's first world (``swarmcov benchmark cc32``'s preset) with each controller,
  fixed and learned, one after the other in this process after a warm-up run: wall and CPU
  time and their ratio (<= 1.5 asked).
- ``figure``: the fitted length (``sqrt(scale)``) by iteration of the terrain preset (seed 0)
  and of Scenario 1 started 10x too large and too small (seed 0).

Every table goes to ``bench/results/bench_hyper-<case>.json`` (``_results.Results``).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

from _results import Results

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

TRUE_SCALE = 0.04
TERRAIN_LENGTHS = (0.02, 0.035, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3)
LEARN = {"estimation.hyperparameters": "marginal_likelihood"}


def _rmse(result) -> float:
    return math.sqrt(max(float(result.metrics["mse"][-1]), 0.0))


def _run(config, seed: int):
    from swarmcov import run

    return run(config, seed=seed)


def scenario1(args: argparse.Namespace) -> None:
    import swarmcov

    rec = Results("bench_hyper-scenario1")
    base = swarmcov.load_scenario("scenario1")
    cases = {
        "fixed 0.04 (true)": {"estimation.scale": TRUE_SCALE},
        "fixed 0.4 (10x)": {"estimation.scale": 0.4},
        "fixed 0.004 (1/10)": {"estimation.scale": 0.004},
        "learned from 0.4": {"estimation.scale": 0.4, **LEARN},
        "learned from 0.004": {"estimation.scale": 0.004, **LEARN},
    }
    rows = []
    print(f"{'seed':>4s} " + " ".join(f"{k:>20s}" for k in cases), flush=True)
    for seed in range(args.seeds):
        row = {"seed": seed}
        for label, keys in cases.items():
            result = _run(base.replace_keys(keys), seed)
            row[label] = _rmse(result)
            if "learned" in label:
                row[f"{label}: final scale"] = float(result.metrics["fit_scale"][-1])
        rows.append(row)
        print(f"{seed:4d} " + " ".join(f"{row[k]:20.4f}" for k in cases), flush=True)
    means = {k: statistics.mean(r[k] for r in rows) for k in cases}
    print("mean " + " ".join(f"{means[k]:20.4f}" for k in cases))
    rec.table("final_rmse", rows)
    true = "fixed 0.04 (true)"
    for wrong, learned in (("fixed 0.4 (10x)", "learned from 0.4"),
                           ("fixed 0.004 (1/10)", "learned from 0.004")):  # fmt: skip
        per_seed_true = [r[learned] / r[true] for r in rows]
        per_seed_wrong = [r[wrong] / r[learned] for r in rows]
        scales = [r[f"{learned}: final scale"] for r in rows]
        print(
            f"{learned}: mean RMSE / true fixed {means[learned] / means[true]:.3f} "
            f"(per seed {min(per_seed_true):.3f} to {max(per_seed_true):.3f}); "
            f"{wrong} / learned {means[wrong] / means[learned]:.2f} "
            f"(per seed {min(per_seed_wrong):.2f} to {max(per_seed_wrong):.2f}); "
            f"final scale {min(scales):.4f} to {max(scales):.4f}"
        )
        rec.value(f"{learned} / true", means[learned] / means[true])
        rec.value(f"{wrong} / learned", means[wrong] / means[learned])
        rec.target(f"{learned}: within 1.2x of the true scale", means[learned] <= 1.2 * means[true])
        rec.target(f"{learned}: 2x better than {wrong}", means[wrong] >= 2 * means[learned])
    rec.save()


def terrain(args: argparse.Namespace) -> None:
    import swarmcov

    rec = Results("bench_hyper-terrain")
    base = swarmcov.load_scenario("terrain")
    noise = base.field.noise_variance
    cases = {"learned": {}}
    for length in TERRAIN_LENGTHS:
        cases[f"fixed {length:g}"] = {
            "estimation.hyperparameters": "fixed",
            "estimation.scale": length * length,
            "estimation.noise_variance": noise,
        }
    rows = []
    print(f"{'seed':>4s} " + " ".join(f"{k:>12s}" for k in cases), flush=True)
    for seed in range(args.seeds):
        row = {"seed": seed}
        for label, keys in cases.items():
            result = _run(base.replace_keys(keys) if keys else base, seed)
            row[label] = _rmse(result)
            if label == "learned":
                row["learned: final length"] = math.sqrt(float(result.metrics["fit_scale"][-1]))
        rows.append(row)
        print(f"{seed:4d} " + " ".join(f"{row[k]:12.4f}" for k in cases), flush=True)
    means = {k: statistics.mean(r[k] for r in rows) for k in cases}
    print("mean " + " ".join(f"{means[k]:12.4f}" for k in cases))
    fixed = {k: v for k, v in means.items() if k != "learned"}
    best = min(fixed, key=fixed.__getitem__)
    lengths = [r["learned: final length"] for r in rows]
    print(
        f"learned / best fixed ({best}): {means['learned'] / fixed[best]:.3f}; learned final "
        f"length {min(lengths):.4f} to {max(lengths):.4f}"
    )
    rec.table("final_rmse", rows)
    rec.value("best_fixed", best)
    rec.value("learned / best fixed", means["learned"] / fixed[best])
    rec.target("learned within 1.2x of the best fixed scale", means["learned"] <= 1.2 * fixed[best])
    rec.save()


def cost(args: argparse.Namespace) -> None:
    import tempfile
    from dataclasses import replace

    from swarmcov.experiments.benchmark import load_benchmark

    rec = Results("bench_hyper-cost")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        preset = load_benchmark("cc32").with_world_root(Path(tmp) / "worlds")
        preset.write_worlds()
        bench = replace(preset.with_seeds(1), worlds=preset.worlds[:1])
        specs = [s for s in bench.runs() if s.param_dict()["controller"] in args.controllers]
        if not specs:
            sys.exit(f"bench_hyper: no cc32 controller among {args.controllers}")
        warm = specs[0].config.replace_keys({"mission.time_limit_s": 20.0, **LEARN})
        _run(warm, 99)  # compile, warm up
        print(f"{'controller':14s} {'mode':8s} {'wall s':>8s} {'CPU s':>8s} {'RMSE':>8s}")
        for spec in specs:
            timed = {}
            for mode, keys in (("fixed", {}), ("learned", LEARN)):
                config = spec.config.replace_keys(keys) if keys else spec.config
                t0, c0 = time.perf_counter(), time.process_time()
                result = _run(config, spec.seed)
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                name = spec.param_dict()["controller"]
                timed[mode] = (wall, cpu)
                rows.append(
                    {
                        "controller": name,
                        "mode": mode,
                        "wall_s": wall,
                        "cpu_s": cpu,
                        "final_rmse": _rmse(result),
                    }  # fmt: skip
                )
                print(f"{name:14s} {mode:8s} {wall:8.1f} {cpu:8.1f} {_rmse(result):8.4f}")
            ratio = timed["learned"][0] / timed["fixed"][0]
            cpu_ratio = timed["learned"][1] / timed["fixed"][1]
            print(f"{'':14s} learned / fixed: wall {ratio:.2f}, CPU {cpu_ratio:.2f}", flush=True)
            rec.value(f"{spec.param_dict()['controller']}: wall ratio", ratio)
            rec.value(f"{spec.param_dict()['controller']}: cpu ratio", cpu_ratio)
            rec.target(f"{spec.param_dict()['controller']}: CPU ratio <= 1.5", cpu_ratio <= 1.5)
    rec.table("runs", rows)
    rec.save()


def figure(args: argparse.Namespace) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import swarmcov
    from swarmcov.io import write_bytes_atomic

    runs = [
        ("terrain, from 0.1", swarmcov.load_scenario("terrain"), None),
        ("Scenario 1, from 0.63 (scale 0.4)", swarmcov.load_scenario("scenario1"), 0.4),
        ("Scenario 1, from 0.063 (scale 0.004)", swarmcov.load_scenario("scenario1"), 0.004),
    ]
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=120)
    for label, config, scale in runs:
        if scale is not None:
            config = config.replace_keys({"estimation.scale": scale, **LEARN})
        m = _run(config, 0).metrics
        ax.plot(m["iteration"], [math.sqrt(s) for s in m["fit_scale"]], label=label)
    ax.axhline(math.sqrt(TRUE_SCALE), color="grey", ls="--", lw=1, label="Scenario 1's true 0.2")
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("fitted length sqrt(scale)")
    ax.set_title("The GP's fitted length scale during a mission (seed 0)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    write_bytes_atomic(Path(args.out), buf.getvalue())
    print(f"wrote {args.out}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="case", required=True)
    s1 = sub.add_parser("scenario1")
    s1.add_argument("--seeds", type=int, default=10)
    te = sub.add_parser("terrain")
    te.add_argument("--seeds", type=int, default=3)
    co = sub.add_parser("cost")
    co.add_argument("--controllers", nargs="+", default=["lloyd", "ucb"])
    fi = sub.add_parser("figure")
    fi.add_argument("--out", default="docs/figures/hyper_scale.png")
    args = p.parse_args()
    {"scenario1": scenario1, "terrain": terrain, "cost": cost, "figure": figure}[args.case](args)


if __name__ == "__main__":
    main()
