"""The held-out evaluation scenarios: the ``"eval"`` seed stream, cached per process and on disk."""

from __future__ import annotations

import hashlib
import zipfile
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from sb3_ocean.ocean.files import atomic_write_path
from sb3_ocean.ocean.generator import VALIDATION_START
from sb3_ocean.ocean.scenario import SEASONS, Scenario

#: Generated evaluation scenarios kept per process (about 1.1 MB each on the paper's grid): one
#: season's 100 "groups" fit, so the cells of a season share them.
SCENARIO_CACHE_SIZE = 128



#: Most scenarios one evaluation generates (the paper uses 100 per season; each costs about 0.2-0.5 s
#: and 1.1 MB in the cache), so that a mistyped count is refused at once rather than running for days.
MAX_EVAL_SCENARIOS = 10_000


def check_count(name: str, value: Any) -> int:
    """``value`` as an int when it is an integer in [1, :data:`MAX_EVAL_SCENARIOS`]; else a ValueError
    naming ``name`` and the range.

    :param name: the argument's name, for the message
    :param value: the value given
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if value > MAX_EVAL_SCENARIOS:
        raise ValueError(
            f"{name} must be at most {MAX_EVAL_SCENARIOS:,} (scenarios are generated one by one, about 0.3 s "
            f"each), got {value:,}; evaluate in several runs of distinct seeds for more"
        )
    return int(value)


@lru_cache(maxsize=SCENARIO_CACHE_SIZE)
def _eval_scenario(season: str, index: int, generator: Any, cache_dir: str | None = None) -> Scenario:
    from sb3_ocean.ocean.generator import GENERATOR_NAME, generate_scenario, scenario_seed

    seed = scenario_seed("eval", season, index)
    if cache_dir is None:
        return generate_scenario(season, seed, generator)
    # The generator's name/version and its whole config are in the file name: a changed generator
    # never reads a stale file.
    tag = hashlib.sha1(f"{GENERATOR_NAME}|{generator!r}".encode()).hexdigest()[:12]
    path = Path(cache_dir) / f"{season}_{seed}_{tag}.npz"
    if path.is_file():
        try:
            return _load_scenario(path)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            pass  # unreadable (e.g. a partial copy): generate and overwrite
    scenario = generate_scenario(season, seed, generator)
    _save_scenario(scenario, path)
    return scenario


def _save_scenario(scenario: Scenario, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        np.savez(
            tmp,
            lon=scenario.grid.lon,
            lat=scenario.grid.lat,
            truth=scenario.truth,
            background=scenario.background,
            sea=scenario.sea,
            barrier=scenario.barrier,
            truth_times_h=scenario.truth_times_h,
            background_times_h=scenario.background_times_h,
            season=scenario.season,
            seed=-1 if scenario.seed is None else scenario.seed,
            provenance=scenario.provenance,
        )

    # atomic: concurrent workers never read a half-written file
    atomic_write_path(path, write, suffix=".npz")


def _load_scenario(path: Path) -> Scenario:
    from sb3_ocean.ocean.grid import Grid

    with np.load(path) as z:
        seed = int(z["seed"])
        return Scenario(
            grid=Grid(lon=z["lon"], lat=z["lat"]),
            truth=z["truth"],
            background=z["background"],
            sea=z["sea"],
            barrier=z["barrier"],
            truth_times_h=z["truth_times_h"],
            background_times_h=z["background_times_h"],
            season=str(z["season"]),
            seed=None if seed < 0 else seed,
            provenance=str(z["provenance"]),
        )


def eval_scenarios(
    season: str,
    n_scenarios: int,
    generator: Any = None,
    start: int = 0,
    cache_dir: str | Path | None = None,
    progress: bool = False,
) -> list[Scenario]:
    """The held-out scenarios ``start .. start + n_scenarios - 1`` of a season's ``"eval"`` seed stream.

    Generated scenarios are cached per process (the last :data:`SCENARIO_CACHE_SIZE`), so the cells
    of a grid that share a season, and a callback's repeated evaluations, generate them once; with
    ``cache_dir`` they are also stored there (``.npz``, bit-exact, about 1.1 MB each on the paper's
    grid) and read back by later runs and other processes instead of generated again.

    :param season: one of :data:`~sb3_ocean.ocean.scenario.SEASONS`
    :param n_scenarios: how many, > 0
    :param generator: a ``GeneratorConfig``, None for the defaults
    :param start: index of the first, >= 0; a test range (``start`` below :data:`VALIDATION_START`)
        must end by :data:`VALIDATION_START`, so test and validation scenarios never mix
    :param cache_dir: folder of the on-disk scenario cache, or None for none
    :param progress: show a progress bar on stderr (tqdm) once generating takes over 2 s
    """
    if season not in SEASONS:
        raise ValueError(f"season must be one of {list(SEASONS)}, got {season!r}")
    n = check_count("n_scenarios", n_scenarios)
    if isinstance(start, bool) or not isinstance(start, (int, np.integer)) or start < 0:
        raise ValueError(f"start must be a non-negative integer, got {start!r}")
    if start < VALIDATION_START < start + n:
        raise ValueError(
            f"start + n_scenarios must be at most {VALIDATION_START:,} for test scenarios (indices from "
            f"{VALIDATION_START:,} on are the validation scenarios), got start={start}, n_scenarios={n}"
        )
    cache = None if cache_dir is None else str(cache_dir)
    with progress_bar(n, f"{season} scenarios", "scenario", progress) as bar:
        scenarios = []
        for i in range(n):
            scenarios.append(_eval_scenario(season, int(start) + i, generator, cache))
            bar.update(1)
    return scenarios


#: Seconds before a progress bar appears: shorter steps print nothing.
PROGRESS_DELAY_S = 2.0

#: Seconds between redraws of a shown progress bar while one step runs (its elapsed time moves on).
PROGRESS_REDRAW_S = 1.0


def progress_bar(total: int, description: str, unit: str, enabled: bool) -> Any:
    """A tqdm bar on stderr that appears after :data:`PROGRESS_DELAY_S` (a no-op bar when not
    ``enabled``); use it as a context manager and call ``update(k)``.

    tqdm draws only when ``update`` is called; this bar is also redrawn every
    :data:`PROGRESS_REDRAW_S` from the delay on, so a single long step (the first of a plan on a large
    grid, a model loading) shows the bar and its elapsed time too. It is erased when closed.

    :param total: steps in all
    :param description: what is counted, e.g. ``"winter scenarios"``
    :param unit: one step's name
    :param enabled: show it
    """
    import sys

    if not isinstance(enabled, bool):
        raise ValueError(f"progress must be True or False, got {enabled!r}")
    return _redrawn_bar_class()(
        total=total,
        desc=description,
        unit=unit,
        delay=PROGRESS_DELAY_S,
        file=sys.stderr,
        disable=not enabled,
        leave=False,
    )


@lru_cache(maxsize=1)
def _redrawn_bar_class() -> type:
    """The tqdm subclass of :func:`progress_bar` (built on first use: tqdm is imported then)."""
    import threading
    import time

    from tqdm import tqdm

    class RedrawnBar(tqdm):  # type: ignore[misc]
        """A tqdm bar that a daemon thread redraws from ``delay`` on, until it is closed."""

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.stopped = threading.Event()
            self.redrawing: threading.Thread | None = None
            if not self.disable:
                self.redrawing = threading.Thread(target=self.redraw, daemon=True, name="sb3-ocean progress")
                self.redrawing.start()

        def redraw(self) -> None:
            wait = self.delay
            while not self.stopped.wait(wait):
                # Under the bar's lock, so that a bar being closed (disabled, then erased) is not drawn again.
                with self.get_lock():
                    if self.disable:
                        return
                    self.refresh(nolock=True)
                    # tqdm erases on close only a bar it has drawn since the delay: say this one was.
                    self.last_print_t = time.time()
                wait = PROGRESS_REDRAW_S

        def close(self) -> None:
            stopped = getattr(self, "stopped", None)
            if stopped is not None:
                stopped.set()
                redrawing = self.redrawing
                if redrawing is not None and redrawing is not threading.current_thread():
                    redrawing.join(timeout=5.0)
            super().close()

    return RedrawnBar


def validation_scenarios(
    season: str, n_scenarios: int, generator: Any = None, cache_dir: str | Path | None = None
) -> list[Scenario]:
    """The first ``n_scenarios`` validation scenarios of a season: :func:`eval_scenarios` from
    :data:`VALIDATION_START`, disjoint from every test scenario.

    :param season: one of :data:`~sb3_ocean.ocean.scenario.SEASONS`
    :param n_scenarios: how many, > 0
    :param generator: a ``GeneratorConfig``, None for the defaults
    :param cache_dir: folder of the on-disk scenario cache, or None for none
    """
    return eval_scenarios(season, n_scenarios, generator, start=VALIDATION_START, cache_dir=cache_dir)


def clear_scenario_cache() -> None:
    """Forget the scenarios :func:`eval_scenarios` cached in this process (the disk cache stays)."""
    _eval_scenario.cache_clear()
