"""The demo, the main job on the built-in default: the paper's plates played by the simulated
glove and the simulated pair, rendered (`python -m handsculpt.demo`: job.main).

Modules: `scene` (sizes, meshes, materials, camera, pictures), `plates` (the one-hand plates and
the bake and render steps every plate shares), `hands_plate` (plate 3, both hands), `job` (the
run, its report and the command line). The names tests and scripts use are also here.
"""

from .job import *  # noqa: F403  (the names of job.__all__)
from .job import __all__ as __all__
