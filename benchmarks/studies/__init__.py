"""Studies: ``python -m benchmarks study NAME``, each module's ``run(rep, **options)``."""
