"""`handsculpt worker [SCHEDULER]`: Dask worker processes for `handsculpt batch --scheduler`.

    handsculpt worker tcp://10.0.0.5:8786 --nworkers 2
    DASK_SCHEDULER_ADDRESS=tcp://10.0.0.5:8786 handsculpt worker

Checks this machine's environment first (handsculpt, the compiled core's build, bpy, Python:
handsculpt.batch.environment) and refuses, exit status 1, when it is broken or differs from
what a client published on the scheduler; then runs --nworkers Dask worker processes, each
under a nanny that restarts it when it dies, each running --nthreads tasks at a time with
--kernel-threads threads for handsculpt's own kernels (HANDSCULPT_NUM_THREADS), until SIGINT or
SIGTERM. Each worker process loads this module as its Dask preload (dask_setup), so
`dask worker SCHEDULER --preload handsculpt.batch.worker` gives the same checks in workers
started by Dask's own command.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import signal
import sys

from .argtypes import check_address, local_directory, positive_int, scheduler_address
from .environment import METADATA_KEY, SCHEDULER_ENV, clean_bpy_path, differences, environment
from .mesh import BatchError

__all__ = ["add_arguments", "dask_setup", "run_from_args"]

THREADS_VARIABLE = "HANDSCULPT_NUM_THREADS"
# Seconds the nannies get to close their workers (and unregister them) on SIGINT/SIGTERM.
CLOSE_TIMEOUT = 10.0

# Under "distributed": the worker processes log through Dask's handler and format.
logger = logging.getLogger("distributed.handsculpt")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scheduler", nargs="?", metavar="SCHEDULER", default=None,
                        type=scheduler_address,
                        help=f"the Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: the "
                             f"{SCHEDULER_ENV} environment variable)")
    parser.add_argument("--nworkers", type=positive_int, default=1, metavar="N",
                        help="worker processes (default 1)")
    parser.add_argument("--nthreads", type=positive_int, default=1, metavar="T",
                        help="tasks each worker process runs at a time (default 1)")
    parser.add_argument("--kernel-threads", type=positive_int, default=None, metavar="K",
                        help=f"threads of handsculpt's kernels in each worker process "
                             f"({THREADS_VARIABLE}; default: CPU count // N = "
                             f"{_default_kernel_threads(1)} // N)")
    parser.add_argument("--name", default=None,
                        help="the worker's name on the scheduler (NAME-0, NAME-1, ... with "
                             "--nworkers > 1; default: its address)")
    parser.add_argument("--local-directory", default=None, metavar="DIR",
                        type=local_directory,
                        help="the workers' scratch folder, a folder or a new one in a folder "
                             "this user can write in (default: Dask's, under the temporary "
                             "folder)")


def _default_kernel_threads(nworkers: int) -> int:
    return max(1, (os.cpu_count() or 1) // nworkers)


def _versions(env: dict) -> str:
    return (f"handsculpt {env['handsculpt']}, core {env['core']}, bpy {env['bpy']}, "
            f"Python {env['python']}")


def _refusal(mine: dict, published: dict) -> str | None:
    lines = differences(mine, published, "the client")
    if not lines:
        return None
    client = f" (on {published['host']})" if published.get("host") else ""
    return (f"this machine ({mine['host']}) does not match the client{client} that published "
            f"its environment on the scheduler: " + "; ".join(lines)
            + ". Every worker needs the client's handsculpt, core build, bpy and Python")


async def _published(address: str) -> dict | None:
    """The environment a client published on the scheduler (None: none yet). OSError (or
    TimeoutError) when the scheduler cannot be reached within Dask's connect timeout."""
    from distributed.core import rpc  # noqa: PLC0415

    async with rpc(address) as scheduler:
        return await scheduler.get_metadata(keys=[METADATA_KEY], default=None)


async def dask_setup(worker) -> None:
    """Dask preload hook (`dask worker ADDR --preload handsculpt.batch.worker` works too):
    clean_bpy_path, HANDSCULPT_NUM_THREADS (set_num_threads from the variable where it is set),
    the environment check against the metadata a client published on the scheduler.

    Refuses (a broken environment, one that differs from the published one, a bad
    HANDSCULPT_NUM_THREADS) by logging the message and raising SystemExit with it: Dask logs
    and ignores an Exception from a preload (the worker would start and register anyway),
    while SystemExit ends the worker process (exit status 1) before it registers, so its nanny
    fails to start and `dask worker` / `handsculpt worker` exit 1. A coroutine: Dask awaits it,
    and it asks the scheduler over the worker's own connection. A scheduler it cannot reach is
    logged and not a refusal (each task checks its environment again)."""
    try:
        mine = _setup_threads_and_environment()
        try:
            published = await worker.scheduler.get_metadata(keys=[METADATA_KEY], default=None)
        except (OSError, TimeoutError) as e:
            logger.warning("handsculpt worker: could not read the client's environment from "
                           "the scheduler (%s); each task checks it", e)
            published = None
        message = _refusal(mine, published) if published else None
        if message:
            raise BatchError(message)
    except BatchError as e:
        logger.error("handsculpt worker refuses: %s", e)
        raise SystemExit(f"handsculpt worker refuses: {e}") from None
    import handsculpt as hs  # noqa: PLC0415

    logger.info("handsculpt worker: %s, kernel threads: %d", _versions(mine),
                hs.get_num_threads())


def _setup_threads_and_environment() -> dict:
    clean_bpy_path()
    import handsculpt as hs  # noqa: PLC0415

    threads = os.environ.get(THREADS_VARIABLE)
    if threads:
        try:
            count = int(threads)
        except ValueError:
            raise BatchError(f"{THREADS_VARIABLE}={threads!r} is not a whole number") from None
        hs.set_num_threads(count)
    return environment()


def _scheduler_closed(error: BaseException) -> bool:
    """Whether a worker's failure to start comes from the scheduler's connection closing (the
    scheduler shut down while the worker was registering)."""
    from distributed.comm.core import CommClosedError  # noqa: PLC0415

    seen = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, CommClosedError):
            return True
        seen.add(id(error))
        error = error.__cause__ or error.__context__
    return False


async def _serve(address: str, args: argparse.Namespace, kernel_threads: int) -> int:
    from distributed import Nanny  # noqa: PLC0415

    n = args.nworkers
    nannies = [
        Nanny(address, nthreads=args.nthreads,
              name=(args.name if n == 1 or args.name is None else f"{args.name}-{i}"),
              local_directory=args.local_directory, preload=[__name__],
              env={THREADS_VARIABLE: str(kernel_threads)},
              # The machine's memory split evenly between the worker processes (Dask's "auto"
              # would give each cores-per-worker / cores of it: 1/16 for a 1-task worker on 16
              # cores, where a Blender export of a large mesh may need more).
              memory_limit=1.0 / n)
        for i in range(n)]
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    caught: list[int] = []

    def on_signal(signum: int) -> None:
        caught.append(signum)
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, on_signal, signum)

    async def run_nannies() -> None:
        await asyncio.gather(*nannies)
        await asyncio.gather(*(nanny.finished() for nanny in nannies))

    running = asyncio.create_task(run_nannies())
    stopping = asyncio.create_task(stop.wait())
    try:
        await asyncio.wait([running, stopping], return_when=asyncio.FIRST_COMPLETED)
    finally:
        for signum in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(signum)
        stopping.cancel()
    status = 0
    if running.done():
        error = running.exception()
        if error is not None and _scheduler_closed(error):
            error = None                 # it closed while a worker was still starting
        if error is not None:
            print(f"handsculpt worker: a worker process did not start: {error}",
                  file=sys.stderr, flush=True)
            status = 1
        else:
            print("handsculpt worker: the workers stopped (the scheduler closed them)",
                  file=sys.stderr, flush=True)
    else:
        running.cancel()
        print(f"handsculpt worker: {signal.Signals(caught[0]).name}, stopping the workers",
              file=sys.stderr, flush=True)
    await asyncio.gather(
        *(nanny.close(timeout=CLOSE_TIMEOUT, reason="handsculpt-worker-stop")
          for nanny in nannies),
        return_exceptions=True)
    await asyncio.gather(running, return_exceptions=True)
    return status


def run_from_args(args: argparse.Namespace) -> int:
    """2 and a message naming DASK_SCHEDULER_ADDRESS where no scheduler is given or it is not
    an address (argtypes.check_address, as for the SCHEDULER argument); 1 and a
    message where this machine's environment is broken, the scheduler cannot be reached or a
    client published a different environment there, or a worker process did not start; else
    runs the worker processes until SIGINT/SIGTERM (or the scheduler closes them): 0."""
    address = args.scheduler or os.environ.get(SCHEDULER_ENV)
    if not address:
        print(f"handsculpt worker: no scheduler: give its address (handsculpt worker "
              f"tcp://HOST:8786) or set {SCHEDULER_ENV}", file=sys.stderr)
        return 2
    if not args.scheduler:
        try:
            address = check_address(address)
        except ValueError as e:
            print(f"handsculpt worker: {SCHEDULER_ENV}={address}: {e}", file=sys.stderr)
            return 2
    try:
        import distributed  # noqa: F401, PLC0415
    except ImportError as e:
        print(f"handsculpt worker: Dask's distributed does not import ({e}): "
              f"{sys.executable} -m pip install 'handsculpt[cluster]'", file=sys.stderr)
        return 1
    try:
        mine = environment()
    except BatchError as e:
        print(f"handsculpt worker: {e}", file=sys.stderr)
        return 1
    kernel_threads = args.kernel_threads or _default_kernel_threads(args.nworkers)
    print(f"handsculpt worker: {_versions(mine)} -> scheduler {address} ({args.nworkers} "
          f"worker process{'es' if args.nworkers > 1 else ''} x {args.nthreads} task"
          f"{'s' if args.nthreads > 1 else ''}, {kernel_threads} kernel thread"
          f"{'s' if kernel_threads > 1 else ''} each)", flush=True)
    try:
        published = asyncio.run(_published(address))
    except (OSError, TimeoutError, ValueError) as e:
        print(f"handsculpt worker: cannot reach the scheduler at {address}: {e}",
              file=sys.stderr)
        return 1
    if published:
        message = _refusal(mine, published)
        if message:
            print(f"handsculpt worker refuses: {message}", file=sys.stderr)
            return 1
    return asyncio.run(_serve(address, args, kernel_threads))
