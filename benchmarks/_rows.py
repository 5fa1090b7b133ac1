"""One benchmark row: its time per step and throughput, printed as it is measured."""

from __future__ import annotations

from typing import Any

__all__ = ["row"]


def row(rows: list[dict[str, Any]], name: str, seconds: float, steps: float,
        **extra: Any) -> None:
    """Append ``name``'s row (``seconds`` for ``steps`` steps) to ``rows`` and print it."""
    rows.append({"name": name, "ns_per_step": 1e9 * seconds / steps,
                 "steps_per_s": steps / seconds, "steps": steps, **extra})
    print(f"  {name:<62s} {1e9 * seconds / steps:12.1f} ns/step "
          f"{steps / seconds:12.3e} steps/s", flush=True)
