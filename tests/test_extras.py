"""The lean core: ``pip install swarmcov`` carries what a mission needs, and what needs an extra
(``sweep``, ``envs``, ``video``) says so in one line naming it.

A process without an extra is simulated by blocking its modules (``sys.modules[name] = None``:
``import name`` then raises ImportError, and ``importlib.util.find_spec`` finds nothing), in a
process of its own, so the suite's other tests keep every package.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

from swarmcov.extras import EXTRAS, MissingExtra, require

PYPROJECT = Path(__file__).parents[1] / "pyproject.toml"
EVERY_EXTRA_MODULE = sorted({m for modules in EXTRAS.values() for m in modules})


def _modules(requirements: list[str]) -> set[str]:
    """The importable modules a list of requirements brings (``dask[distributed]`` brings
    ``dask`` and ``distributed``; ``imageio-ffmpeg`` is ``imageio_ffmpeg``)."""
    out = set()
    for req in requirements:
        m = re.match(r"([A-Za-z0-9_.-]+)(?:\[([^\]]*)\])?", req)
        assert m, req
        out.add(m.group(1).replace("-", "_").lower())
        out.update(x.strip() for x in (m.group(2) or "").split(",") if x.strip())
    return out


def test_the_extras_of_the_package_are_those_the_errors_name():
    project = tomllib.loads(PYPROJECT.read_text())["project"]
    extras = project["optional-dependencies"]
    core = _modules(project["dependencies"])
    for name, modules in EXTRAS.items():
        assert _modules(extras[name]) == set(modules), name
        assert not core & set(modules), name  # none of them in the core
    assert _modules(extras["all"]) == set(EVERY_EXTRA_MODULE)
    assert set(EVERY_EXTRA_MODULE) <= _modules(extras["test"])  # .[test] installs everything


def test_require_names_the_missing_package_and_its_extra(monkeypatch):
    require("sweep", "swarmcov sweep")  # installed here: nothing raised
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(MissingExtra) as err:
        require("sweep", "swarmcov sweep")
    assert str(err.value) == (
        'swarmcov sweep needs pandas, which is not installed: pip install "swarmcov[sweep]"'
    )
    assert isinstance(err.value, ImportError)


def _without(modules: list[str], code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``code`` run in a new interpreter in which ``modules`` cannot be imported."""
    block = "import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in modules)
    return subprocess.run(
        [sys.executable, "-c", block + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def test_a_mission_needs_no_extra(tmp_path):
    """``swarmcov run`` (every file of a run directory), reading the run back, a navigation
    run and a GIF, with no package of any extra."""
    code = """
        from swarmcov.cli import main
        import swarmcov
        assert main(["run", "--quiet", "--out", "run", "--set", "iterations=2",
                     "--robots", "3"]) == 0
        result = swarmcov.load_run("run")
        assert result.iterations == 2
        assert main(["animate", "run", "--out", "run.gif", "--max-frames", "3"]) == 0
        assert main(["navigate", "circle", "--robots", "4", "--out", "nav", "--quiet"]) == 0
        print(sorted(m for m in sys.modules if m.split(".")[0] in MODULES and sys.modules[m]))
    """.replace("MODULES", repr(set(EVERY_EXTRA_MODULE)))
    out = _without(EVERY_EXTRA_MODULE, code, tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"
    names = {p.name for p in (tmp_path / "run").iterdir()}
    assert {"config.toml", "summary.json", "trajectory.npz", "snapshot.png"} <= names
    assert (tmp_path / "run.gif").stat().st_size > 0


def _sweep_file(tmp_path: Path) -> Path:
    path = tmp_path / "study.toml"
    path.write_text('scenario = "scenario1"\nseeds = 1\n[set]\niterations = 1\nrobots = 2\n')
    return path


@pytest.mark.parametrize(
    ("extra", "argv", "what"),
    [
        ("sweep", ["sweep", "STUDY", "--out", "out"], "swarmcov sweep"),
        ("sweep", ["report", "out"], "swarmcov report"),
        ("sweep", ["benchmark", "paper", "--out", "out"], "swarmcov benchmark"),
        ("sweep", ["reproduce", "--quick", "--out", "out"], "swarmcov reproduce"),
        ("video", ["animate", "RUN", "--out", "out.mp4"], "an MP4 animation"),
    ],
)
def test_a_command_without_its_extra_is_one_line_naming_it(tmp_path, extra, argv, what):
    run = tmp_path / "run"
    if extra == "video":
        import swarmcov
        from swarmcov.config import apply_overrides

        config = apply_overrides(swarmcov.load_scenario("scenario1"), ["iterations=1", "robots=2"])
        swarmcov.run(config, seed=0).save(run, snapshot=False)
    argv = [a.replace("STUDY", str(_sweep_file(tmp_path))).replace("RUN", str(run)) for a in argv]
    before = sorted(p.name for p in tmp_path.iterdir())
    code = f"from swarmcov.cli import main\nraise SystemExit(main({json.dumps(argv)}))\n"
    out = _without(list(EXTRAS[extra]), code, tmp_path)
    package = EXTRAS[extra][0].replace("_", "-")
    assert out.returncode == 2, out.stderr
    assert out.stderr == (
        f"swarmcov: error: {what} needs {package}, which is not installed: "
        f'pip install "swarmcov[{extra}]"\n'
    )
    assert out.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_the_environments_without_their_extra_name_it(tmp_path):
    out = _without(["gymnasium", "pettingzoo"], "import swarmcov.envs\n", tmp_path)
    assert out.returncode == 1
    last = out.stderr.strip().splitlines()[-1]
    assert last == (
        "swarmcov.extras.MissingExtra: swarmcov.envs needs gymnasium, which is not installed: "
        'pip install "swarmcov[envs]"'
    )
