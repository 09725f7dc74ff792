"""The keys of a run's files that the config's resolvers compute: `${cream_sweep:}` (the multirun's folder
name) and `${cream_key:...}` (a file-name-safe key of a teacher's source); cream.resolvers registers them
with OmegaConf at start-up (not on import)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def sweep_key() -> str:
    """`${cream_sweep:}`: the multirun's folder name (one per sweep), or `single` outside a multirun.

    Teacher files of an ablation are keyed by it, so seeds, parallel sweeps and SLURM students never read a
    teacher from another sweep.
    """
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return "single"
    return Path(str(HydraConfig.get().sweep.dir)).name


def path_key(*parts: Any) -> str:
    """`${cream_key:${.path}}`: a file-name-safe key of a teacher's source (its folder name and a short hash
    of the whole path), so heads fitted on different pretrained models never share a file."""
    import hashlib
    import re

    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(str(parts[0])).name)[:40] if parts else "none"
    return f"{name}-{hashlib.sha1(repr(parts).encode()).hexdigest()[:8]}"
