"""Speed measurements: ``python -m benchmarks speed NAME``, each module's ``run(rep, **options)``."""
