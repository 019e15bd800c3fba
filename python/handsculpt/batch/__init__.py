"""Batch deformation: recorded glove logs -> point caches of a mesh, with no one at a screen.

    handsculpt batch take1.hslog take2.hslog.gz --mesh apple.blend --object Apple --out caches/
    handsculpt batch take.hslog --mesh bust.obj --anchor "0,0,0,0.001" --format pc2 ply blend
    handsculpt batch both.hslog --mesh ball.ply --out caches/            # a two-hand log
    handsculpt batch t.left.hslog t.right.hslog --pair --mesh ball.ply --out caches/

    handsculpt batch takes/*.hslog --mesh apple.blend --out /shared/caches \\
        --scheduler tcp://sched:8786                                   # on a Dask cluster

Each log is one job: the mesh is loaded in Blender (bpy) from a .blend (object by name) or
through Blender's importers (OBJ, PLY, STL, glTF/GLB, USD, Alembic), bound in the object's local
space to the hand of the log at the bind time (the start of the range unless --bind-time says
otherwise) exactly as the add-on binds (handsculpt.blender.bind_object: the anchor transform maps
the hand's millimetres to the scene, P_c placed on the palm normal at d_c), and deformed at the
frame times start, start + 1/fps, ... (the log resampled by Replay.grids_at) as the add-on
deforms (refit in local space with the bind's parameters, the bind-time P_c). --method earlier
uses the paper's earlier method (§2, hs.bind_earlier / hs.deform_earlier on the same local 7x7
grid, blending parameter --alpha; the projection settings --mode and --dc do not apply). Frames
stream to a
PC2 point cache (local coordinates, what Blender's Mesh Cache modifier reads); optionally
per-frame PLY, a .blend with the mesh and a Mesh Cache modifier, Alembic and USD through
Blender's exporters.

The package: settings.py (BatchSettings, Job), plan.py (a job's frames, the guards, its cut
into chunks), run.py (one chunk deformed and written), outputs.py (the chunks stitched into the
finished files), schedule.py (the chunks and stitches on this process or local worker
processes), cluster.py (the same on a Dask cluster), dispatch.py (run_batch), cli.py (the
command line); checks.py, hands.py, lock.py, mesh.py, pc2.py, files.py below them.

Chunks (--chunk-frames N): a job is cut into chunks of N frames that run in parallel, each
writing its frames at their places in the job's one part (files.py), renamed NAME.pc2 when all
are done. Every frame depends
only on the bind and its own time, so the outputs are byte-identical to an uncut run's for any
N, any --jobs and any kernel thread count. Locally a job is not cut unless --chunk-frames says
so; on a cluster (--scheduler, cluster.py) the default is cluster.CHUNK_FRAMES.

Interruption and resume: the cache is written to NAME.pc2.part with a JSON sidecar
NAME.pc2.part.json saying how many frames are on disk (updated at least twice a second, after a
flush and fsync); --resume truncates the .part to that count and carries on, so the finished file
is byte-identical to an uninterrupted run's (every frame depends only on the bind and its own
time). A finished job leaves NAME.json (settings fingerprint, frames, timings); --resume skips a
job whose NAME.json matches. Jobs are independent and deterministic: results are identical for
any --jobs and any kernel thread count. A resumed part is checked first: one whose sidecar
fingerprint is not this run's (the log, the mesh or a setting changed) or whose header is not this
job's is restarted from frame 0, one shorter than its sidecar says is cut to its complete frames,
and leftover .tmp files are removed; each with a warning.

Guards, before anything is written: every number is checked (finite; d_c at least
MIN_CENTER_DISTANCE_MM from the palm in the central mode); a job whose plan passes --max-frames
or --max-gb (PlanLimits: a stray timestamp in a log, a huge --fps) is refused with the planned
frames and bytes, the sample that stretches the range and the option that allows it; so is one
whose outputs would not fit the free disk space. One run at a time per output folder: run_batch
holds an OutputLock (fcntl.flock, dropped by the kernel however the run ends, SIGKILL included)
and the process running a job one on the job; a second run fails at once naming the first (pid,
host, start time).

Empty results (checks.py): each job's summary, on stderr and in NAME.json
("checks"), names the mapped fraction and the largest displacement over all frames (mm); under
1% mapped or a largest displacement of 0 is a warning, and with --strict a failed job. Mesh axes
(mesh.py): --up-axis / --forward-axis go to the OBJ, PLY and STL importers (glTF,
USD, Alembic and .blend take none: an error), and the summary says which convention each mesh
was read with.

Two hands (hands.py): a two-hand log, or with --pair a left and a right log named
STEM.left.* and STEM.right.*, is one job; each hand is bound to its own grid with its own P_c,
and their displacements combine by --blend-rule (two_hands.TwoHandBinding). A one-hand log runs
exactly as before, byte for byte.
"""

from __future__ import annotations

from .checks import JobFigures
from .cli import add_arguments, main, run_from_args
from .dispatch import run_batch
from .hands import log_stem
from .lock import LOCK_NAME, OutputLock
from .mesh import BatchError, UsageError, load_mesh
from .pc2 import PC2_HEADER, PC2_MAGIC, PC2_MAX_SAMPLES, PC2Writer, pc2_header, read_pc2
from .plan import JobPlan, frame_count, frame_times, plan_job, planned_bytes
from .run import PAUSE_AFTER_ENV, PAUSE_ONCE_ENV, STOP_AFTER_ENV, STOP_EXIT_CODE
from .schedule import run_job
from .settings import FORMATS, PLY_HEADER_BYTES, BatchSettings, Chunk, Job, JobResult, \
    PlanLimits, make_jobs

__all__ = ["BatchError", "BatchSettings", "Chunk", "FORMATS", "Job", "JobFigures", "JobPlan",
           "JobResult", "LOCK_NAME", "OutputLock", "PAUSE_AFTER_ENV", "PAUSE_ONCE_ENV",
           "PC2_HEADER", "PC2_MAGIC", "PC2Writer", "PLY_HEADER_BYTES", "PlanLimits",
           "STOP_AFTER_ENV", "STOP_EXIT_CODE", "add_arguments", "frame_count", "frame_times",
           "pc2_header", "PC2_MAX_SAMPLES",
           "load_mesh", "log_stem", "main", "make_jobs", "plan_job", "planned_bytes", "read_pc2",
           "run_batch", "run_from_args", "run_job", "UsageError"]
