"""Drive a team of unicycle robots simulated outside swarmcov with :class:`swarmcov.Driver`.

The simulator here stands for another simulator, a testbed or real robots: it has its own
clock (physics every 5 ms, the exact arc of constant commands), its own control loop (every
``--control`` seconds, 25 ms by default, not swarmcov's 50 ms step) and its own sensor (each
robot samples the field written below at its position, with noise, once an iteration: at the
first control tick of each; the driver files the samples with its next measurement, the next
iteration's start), and it talks to swarmcov only through poses in and commands out::

    commands = driver.update(poses, measurements=rows, t=clock)   # (v, omega) per robot

At the end it prints the final coverage cost, the mission time, the closest two robots came
(centres, against twice the radius) and the command bounds, and with ``--out DIR`` saves the
run (``swarmcov view DIR`` replays it) and a figure of the paths with the final headings.

    python examples/external_unicycle.py [--iterations 8] [--control 0.025] [--out DIR]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

import swarmcov
from swarmcov.config import apply_overrides
from swarmcov.viz.figures import new_figure, save_figure

PHYSICS_DT = 0.005


def field(points: np.ndarray, bumps: np.ndarray, scale: float) -> np.ndarray:
    """The simulated world's density at ``points (m, 2)``: Scenario 2's bumps."""
    d2 = ((points[:, None, :] - bumps[None, :, :2]) ** 2).sum(axis=2)
    return (bumps[None, :, 2] * np.exp(-d2 / scale)).sum(axis=1)


class UnicycleTeam:
    """Differential-drive robots integrated exactly for constant ``(v, omega)`` over each
    physics tick, the commands saturated at the robots' own limits."""

    def __init__(self, poses: np.ndarray, v_max: float, omega_max: float) -> None:
        self.poses = np.array(poses, dtype=float)
        self.v_max, self.omega_max = v_max, omega_max

    def tick(self, commands: np.ndarray, dt: float) -> None:
        v = np.clip(commands[:, 0], -self.v_max, self.v_max)
        w = np.clip(commands[:, 1], -self.omega_max, self.omega_max)
        x, y, th = self.poses.T
        turn = w * dt
        safe_w = np.where(w == 0.0, 1.0, w)
        chord = np.where(turn != 0.0, 2.0 * v / safe_w * np.sin(turn / 2.0), v * dt)
        mid = th + turn / 2.0
        wrapped = (th + turn + math.pi) % (2.0 * math.pi) - math.pi
        self.poses = np.column_stack([x + chord * np.cos(mid), y + chord * np.sin(mid), wrapped])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=8)
    parser.add_argument("--control", type=float, default=0.025, help="control period, s")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()

    config = apply_overrides(
        swarmcov.load_scenario("scenario2"),
        [f"iterations={args.iterations}", "robots.dynamics=unicycle", "robots.omega_max=3.0"],
    )
    driver = swarmcov.Driver(config, seed=args.seed, sensing="external")
    nc, rc = config.navigation, config.robots
    team = UnicycleTeam(
        np.column_stack([driver.start_positions, np.zeros(driver.n)]), nc.v_max, rc.omega_max
    )
    bumps, scale = np.asarray(config.field.bumps, dtype=float), config.field.scale
    noise = math.sqrt(config.field.noise_variance)
    rng = np.random.default_rng(args.seed + 1)

    clock, next_control, last_iteration = 0.0, 0.0, -1
    commands = np.zeros((driver.n, 2))
    closest = math.inf
    trail = [team.poses[:, :2].copy()]
    while not driver.done:
        if clock >= next_control - 1e-12:  # the robots' control loop
            rows = None
            if driver.iteration != last_iteration:  # sample at every iteration's start
                values = field(team.poses[:, :2], bumps, scale)
                values = values + rng.normal(0.0, noise, driver.n)
                robots = np.arange(driver.n)
                rows = np.column_stack([robots, team.poses[:, :2], values])
                last_iteration = driver.iteration
            commands = driver.update(team.poses, measurements=rows, t=clock)
            next_control += args.control
        team.tick(commands, PHYSICS_DT)
        clock += PHYSICS_DT
        p = team.poses[:, :2]
        d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(driver.n) * 1e9
        closest = min(closest, float(d.min()))
        trail.append(p.copy())

    result = driver.result()
    print(
        f"iterations {result.iterations}, mission time {result.time[-1]:.2f} s "
        f"(simulated clock {clock:.2f} s)"
    )
    print(f"final true coverage cost {result.metrics['cost_true'][-1]:.5f}")
    print(f"closest centres {closest:.5f} (2 r = {2 * rc.radius:.5f})")
    if args.out is not None:
        result.save(args.out)
        figure(np.array(trail), team.poses, config, args.out / "paths.png")
        print(f"saved {args.out}")


def figure(trail: np.ndarray, poses: np.ndarray, config: swarmcov.Config, path: Path) -> None:
    """The robots' paths, their final discs and headings."""
    from matplotlib.patches import Circle

    fig, ax = new_figure((5, 5))
    for x, y, r in config.world.obstacles:
        ax.add_patch(Circle((x, y), r, color="0.6"))
    for i in range(trail.shape[1]):
        ax.plot(trail[:, i, 0], trail[:, i, 1], lw=0.8)
    radius = config.robots.radius
    for x, y, th in poses:
        ax.add_patch(Circle((x, y), radius, fill=False, color="k", lw=0.8))
        ax.plot([x, x + 1.5 * radius * math.cos(th)], [y, y + 1.5 * radius * math.sin(th)], "k")
    x0, x1, y0, y1 = config.world.domain
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_title("unicycle team driven from outside swarmcov")
    save_figure(fig, path)  # written atomically


if __name__ == "__main__":
    main()
