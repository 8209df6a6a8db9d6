"""Controller stage: every robot's goal and explore/exploit decision, chosen by name with
``[controller] name = ...``. Built-in: ``prabowo2019`` (the paper's) and the baselines of
``swarmcov benchmark`` (``docs/benchmark.md``): ``clairvoyant``, ``lloyd``, ``todescato2017``,
``ucb``, ``explore_then_exploit`` and ``centralized_cvt``."""

from .base import Controller, Decision, Observation, Relocating
from .centralized_cvt import CentralizedCVT, CentralizedCVTParams
from .clairvoyant import Clairvoyant, ClairvoyantParams
from .explore_then_exploit import ExploreThenExploit, ExploreThenExploitParams
from .lloyd import Lloyd, LloydParams, lloyd_goals
from .prabowo2019 import Prabowo2019, Prabowo2019Params
from .todescato2017 import Todescato2017, Todescato2017Params
from .ucb import UCB, UCBParams

__all__ = [
    "Controller",
    "Decision",
    "Observation",
    "Relocating",
    "Prabowo2019",
    "Prabowo2019Params",
    "CentralizedCVT",
    "CentralizedCVTParams",
    "Clairvoyant",
    "ClairvoyantParams",
    "ExploreThenExploit",
    "ExploreThenExploitParams",
    "Lloyd",
    "LloydParams",
    "Todescato2017",
    "Todescato2017Params",
    "UCB",
    "UCBParams",
    "lloyd_goals",
]
