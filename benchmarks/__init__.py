"""The benchmark harness: every figure the docs print about speed and fidelity, measured by one command.

    python -m benchmarks speed loop|batch|twin|replay|identify|sweep|tune|ideal [--quick] [--OPTION VALUE ...]
    python -m benchmarks startup [--cold]
    python -m benchmarks study NAME [PATH ...] [--OPTION VALUE ...]
    python -m benchmarks numbers OUT_DIR [CHECKOUT]      # every number the docs print, into one directory
    python -m benchmarks numbers OLD_DIR NEW_DIR --compare
    python -m benchmarks docs [--quick] [--cold] [--only loop,replay,...]   # docs/performance.md, README blocks

Run from a checkout's root. One timer (:mod:`benchmarks.timer`: best of N, the compared paths alternated in
one run), one machine record (:mod:`benchmarks.machine`), one report (:mod:`benchmarks.report`: the lines
printed, the figures beside their targets, written as JSON to ``--json FILE``, default ``out/bench/``).
Each measurement is a module with a ``run(rep, **options)`` function; its keyword arguments are the options
``--OPTION VALUE`` sets, and its ``QUICK`` dict the ones ``--quick`` sets.
"""
