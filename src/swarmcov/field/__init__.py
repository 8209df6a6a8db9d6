"""Fields: the true sensory function phi, one module per kind (``[field] kind``).

Every field is a callable ``field(points (q, 2)) -> (q,)``:

- ``bumps`` (:class:`SensoryField`): the paper's sum of weighted Gaussian bumps;
- ``gaussian_mixture`` (:class:`GaussianMixtureField`): weighted bivariate normal densities;
- ``raster`` (:class:`RasterField`): a grid read from a file, bilinearly interpolated;
- ``coverage_control`` (:class:`CoverageControlField`): a CoverageControl world map;
- ``drifting`` (:class:`DriftingField`): Gaussian features moving and reflecting at the edges;
- ``plume`` (:class:`PlumeField`): gas from sources in the wind, an advection-diffusion solve.

A field that moves has ``time_varying = True`` and is called ``field(points, t)`` (``t`` in
seconds of mission time); the static ones take ``t`` too and ignore it.

See ``docs/fields.md``.
"""

from .bumps import SensoryField
from .coverage_control import CoverageControlField
from .drifting import DriftingField
from .mixture import GaussianMixtureField
from .plume import PlumeField
from .raster import RasterField

__all__ = [
    "SensoryField",
    "GaussianMixtureField",
    "RasterField",
    "CoverageControlField",
    "DriftingField",
    "PlumeField",
]
