"""What a benchmark imports from ``formation``, in this checkout's layout or in 0.3's flat one.

``--before DIR`` runs a benchmark with ``formation`` imported from an older checkout; 0.3 kept its
modules at the package's top level (``formation.trainer``), 0.4 in folders (``formation.training.trainer``).
"""

from __future__ import annotations


def training_entry():
    """``(as_config, register_configs, Trainer, cpu_name)`` of the ``formation`` on the path."""
    try:
        from formation.cli.store import as_config, register_configs
        from formation.runs.provenance import cpu_name
        from formation.training.trainer import Trainer
    except ImportError:  # 0.3's flat modules
        from formation.config_store import as_config, register_configs
        from formation.provenance import cpu_name
        from formation.trainer import Trainer
    return as_config, register_configs, Trainer, cpu_name
