"""Shipping a trained allocator in the package: ``python -m agents.shipping MODEL``.

:func:`ship_model` copies a model saved by training to :data:`agents.policy.SHIPPED_MODEL`
(what ``make_policy("ppo")`` and ``--policies ppo`` load), with the optimiser's state
reset: Adam's two moment estimates are twice the network's size and playing never
reads them (a run resumed from the shipped file starts them afresh). The run's
training record goes beside it as ``ppo_set.json``, with the file it came from and that
file's own steps (``model_timesteps``: a ``best_model.zip`` is older than its run).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from agents.extra import require_rl
from agents.policy import SHIPPED_MODEL, record_of, resolve_model_path

__all__ = ["ship_model", "main"]


def ship_model(source: str | Path, target: str | Path = SHIPPED_MODEL) -> Path:
    """Write the model at ``source`` (a file or a run directory) to ``target``, without optimiser state.

    Returns:
        ``target``; its record is ``target`` with the suffix ``.json``.

    Raises:
        MissingExtraError: Without the rl extra.
        FileNotFoundError: If there is no model at ``source``.
    """
    require_rl("shipping a model")
    from sb3_contrib import MaskablePPO

    source, target = resolve_model_path(source), Path(target)
    model = MaskablePPO.load(source, device="cpu")
    policy = model.policy
    lr = policy.optimizer.param_groups[0]["lr"]
    policy.optimizer = policy.optimizer_class(policy.parameters(), lr=lr, **policy.optimizer_kwargs)
    target.parent.mkdir(parents=True, exist_ok=True)
    model.save(target)
    record_file = record_of(source)
    record = json.loads(record_file.read_text()) if record_file else {}
    record.update(shipped_from=str(source), model_timesteps=int(model.num_timesteps))
    target.with_suffix(".json").write_text(json.dumps(record, indent=2) + "\n")
    return target


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.shipping MODEL [--out PATH]``."""
    p = argparse.ArgumentParser(prog="python -m agents.shipping", description=__doc__.splitlines()[0])
    p.add_argument("model", type=Path, help="a model file (e.g. runs/set/best_model.zip) or a run directory")
    p.add_argument("--out", type=Path, default=SHIPPED_MODEL, help="where to write it (default: the shipped model)")
    args = p.parse_args(argv)
    try:
        path = ship_model(args.model, args.out)
    except (ImportError, FileNotFoundError, ValueError) as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    print(f"shipped {args.model} as {path} ({path.stat().st_size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
