"""Commands of the ``mavkin`` CLI: one module each (run, analyze, sim), above everything else."""
