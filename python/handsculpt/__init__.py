"""HandSculpt: sculpt meshes with a glove-driven parametric hand surface.

After Wong, Lau and Ma, "Virtual 3D Sculpturing with a Parametric Hand Surface". The maths lives
in the C++ module ``handsculpt._core``; this package re-exports it.
"""

from . import devices, hand, logs, sample
from ._core import (
    BezierHandSurface,
    Binding,
    CentralProjection,
    EarlierBinding,
    HandSurface,
    ParallelProjection,
    Projection,
    ProjectionWarning,
    bind,
    bind_earlier,
    blend_weights,
    chord_parameters,
    combine_offsets,
    deform,
    deform_earlier,
    extend_grid,
    get_num_threads,
    kernel_isa,
    set_num_threads,
    uniform_parameters,
)
from . import two_hands  # after _core: it builds on bind and deform

__version__ = "0.1.0"

__all__ = [
    "BezierHandSurface",
    "Binding",
    "CentralProjection",
    "EarlierBinding",
    "HandSurface",
    "ParallelProjection",
    "Projection",
    "ProjectionWarning",
    "bind",
    "bind_earlier",
    "blend_weights",
    "chord_parameters",
    "combine_offsets",
    "deform",
    "deform_earlier",
    "extend_grid",
    "get_num_threads",
    "kernel_isa",
    "set_num_threads",
    "devices",
    "hand",
    "logs",
    "sample",
    "two_hands",
    "uniform_parameters",
]
