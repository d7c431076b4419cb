"""Post-processing of fiberpipe trajectories (thesis Sec. 2.15.4, 3.2.3-3.2.4, 3.3.2, 4.2.4).

One module per observable: plain functions of arrays returning an ``xarray.Dataset`` with units and the thesis
equation in the attributes, and the class that adapts them to trajectories (``Order(start=0).compute(path)``,
analysis/base.py: declared parameters, computed on files or arrays). ``catalogue.KINDS`` is the set of classes;
``runner`` writes their results (``fiberpipe analyze``). See docs/analysis.md.
"""

from .base import Analysis, AnalysisError, FrameAnalysis, Parameter, trajectory_from_arrays
from .catalogue import KINDS
from .clusters import Clusters, find_clusters
from .diffusion import Diffusion, diffusivities, short_time_diffusivities
from .elastic import Elastic, contact_separations, elastic_energy
from .hexatic import Hexatic, hexatic_order
from .order import Order, order_parameters, q_tensor
from .pairs import Pairs, pair_distributions
from .phase import Phase, classify_phase
from .segregation import Segregation, intensity_of_segregation
from .statistics import block_average, summarise, t_interval
from .stress import Stress, stress_analysis, stress_series

__all__ = [
    "KINDS",
    "Analysis",
    "AnalysisError",
    "Clusters",
    "Diffusion",
    "Elastic",
    "FrameAnalysis",
    "Hexatic",
    "Order",
    "Pairs",
    "Parameter",
    "Phase",
    "Segregation",
    "Stress",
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
    "trajectory_from_arrays",
]  # fmt: skip
