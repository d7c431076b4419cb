"""Post-processing of fiberpipe trajectories (thesis Sec. 2.15.4, 3.2.3-3.2.4, 3.3.2, 4.2.4).

One module per observable, each a plain function of arrays returning an ``xarray.Dataset`` with units and the
thesis equation in the attributes; ``runner`` applies them chunk-wise to trajectory files (``fiberpipe analyze``).
See docs/analysis.md.
"""

from .clusters import find_clusters
from .contacts import AnalysisError
from .diffusion import diffusivities, short_time_diffusivities
from .elastic import contact_separations, elastic_energy
from .hexatic import hexatic_order
from .order import order_parameters, q_tensor
from .pairs import pair_distributions
from .phase import classify_phase
from .segregation import intensity_of_segregation
from .statistics import block_average, summarise, t_interval
from .stress import stress_analysis, stress_series

__all__ = [
    "AnalysisError",
    "block_average",
    "classify_phase",
    "contact_separations",
    "diffusivities",
    "elastic_energy",
    "find_clusters",
    "hexatic_order",
    "intensity_of_segregation",
    "order_parameters",
    "pair_distributions",
    "q_tensor",
    "short_time_diffusivities",
    "stress_analysis",
    "stress_series",
    "summarise",
    "t_interval",
]  # fmt: skip
