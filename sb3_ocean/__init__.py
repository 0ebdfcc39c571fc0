"""sb3-ocean: Stable-Baselines3 algorithms and environments for planning ocean survey paths."""

from pathlib import Path

__version__ = (Path(__file__).parent / "version.txt").read_text(encoding="utf-8").strip()

__all__ = ["__version__"]
