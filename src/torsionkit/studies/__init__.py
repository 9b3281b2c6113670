"""Study files, the study runner, screening, sweeps and designs of experiments."""
