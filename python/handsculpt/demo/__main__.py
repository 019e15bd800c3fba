"""`python -m handsculpt.demo`: the demo's command line (job.main)."""

from .job import main

main()
