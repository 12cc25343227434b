"""Test suites: fixed, seeded sets of episodes that every policy is scored on.

A suite is a YAML or JSON file (data, not code)::

    name: randomized-test         # label in the tables
    scenario: randomized          # a preset name, a scenario file, or a mapping of fields
    overrides: {duration: 10.0}   # optional: scenario fields changed for every episode
    seeds: {start: 1000000, count: 100}   # or a list of seeds
    episodes: 100                 # optional: use only the first N seeds
    dt: 0.001                     # optional env settings: control period [s],
    u_max: 10.0                   #   actuator saturation [V],
    obs_noise: [0.0, 0.0]         #   measurement noise std (angle [deg], rate [deg/s])
    tv_budget: {max: 30.0, reason: "3 x ASTSMC's TV(u) on this suite"}   # optional [V/s]

A row whose mean TV(u) (the total variation of the command per second) exceeds the suite's
``tv_budget`` is marked on the leaderboard and ranked after every row within it.

The shipped suites (``paper-nominal``, ``paper-perturbed``, ``randomized-test``, ``ood``) live in
``astsmc_gym/suites/``. Their seeds are **test seeds**: every seed at or above
:data:`FIRST_TEST_SEED` is reserved for testing. Training draws its episodes from
:data:`TRAIN_SEEDS` and validation from :data:`VALIDATION_SEEDS`, both below it, and
:func:`check_training_seeds` refuses anything else.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from astsmc_gym.datafiles import read_data_file
from astsmc_gym.env import check_settings, parse_noise
from astsmc_gym.params import DT, U_MAX
from astsmc_gym.scenarios import Scenario, resolve_scenario
from astsmc_gym.schema import SeedRange, SuiteData, check, check_periods

__all__ = [
    "FIRST_TEST_SEED",
    "SUITES",
    "TRAIN_SEEDS",
    "VALIDATION_SEEDS",
    "VALIDATION_SUITE",
    "VALIDATION_TWINS",
    "Suite",
    "check_test_seeds",
    "check_training_seeds",
    "get_suite",
    "load_suite",
]

SUITE_DIR = Path(__file__).with_name("suites")
FIRST_TEST_SEED = 1_000_000  #: seeds from here on are reserved for the test suites
TRAIN_SEEDS = range(0, 900_000)  #: seeds training episodes are drawn from
VALIDATION_SEEDS = range(900_000, FIRST_TEST_SEED)  #: seeds of validation suites
_KEYS = tuple(SuiteData.model_fields)


@dataclass(frozen=True)
class Suite:
    """A named, seeded set of episodes.

    Attributes:
        name: label in the tables.
        scenario: the scenario the episodes are drawn from (overrides applied).
        seeds: one seed per episode.
        dt: control period of the env [s].
        u_max: actuator saturation of the env [V].
        obs_noise: the env's measurement noise std (angle [deg], rate [deg/s]).
        tv_budget: the largest mean TV(u) [V/s] a row may have to rank as within budget
            (None: no budget).
        budget_reason: why the budget is what it is (shown with the tables).

    """

    name: str
    scenario: Scenario
    seeds: tuple[int, ...] = field(default=())
    dt: float = DT
    u_max: float = U_MAX
    obs_noise: tuple[float, float] = (0.0, 0.0)
    tv_budget: float | None = None
    budget_reason: str = ""

    @property
    def env_settings(self) -> dict[str, Any]:
        """The env settings of the suite, as keyword arguments of the envs and of ``rollout``."""
        return {"dt": self.dt, "u_max": self.u_max, "obs_noise": self.obs_noise}

    def within_budget(self, tv_u: float) -> bool | None:
        """Whether a mean TV(u) of ``tv_u`` [V/s] is within the suite's budget (None: no budget)."""
        return None if self.tv_budget is None else bool(tv_u <= self.tv_budget)

    @property
    def episodes(self) -> int:
        """Number of episodes."""
        return len(self.seeds)

    def head(self, episodes: int) -> Suite:
        """The same suite with only its first ``episodes`` seeds."""
        if episodes < 1:
            raise ValueError(f"episodes: expected a positive number, got {episodes}")
        if episodes > len(self.seeds):
            raise ValueError(f"episodes: suite {self.name!r} has {len(self.seeds)} episodes, asked for {episodes}")
        return replace(self, seeds=self.seeds[:episodes])


def _seeds(value: SeedRange | list[int], where: str) -> tuple[int, ...]:
    """The validated ``seeds`` entry as a tuple (a list must not repeat a seed)."""
    if isinstance(value, SeedRange):
        return tuple(range(value.start, value.start + value.count))
    if len(set(value)) != len(value):
        repeated = next(s for s in value if value.count(s) > 1)
        raise ValueError(f"{where}: seeds: the list repeats the seed {repeated}")
    return tuple(value)


def suite_from_data(data: Mapping[str, Any], where: str = "suite") -> Suite:
    """Build a suite from its written form (see the module docstring), checked by
    :class:`astsmc_gym.schema.SuiteData` (strict types, no unknown keys) and against the
    limits on its size (:func:`astsmc_gym.schema.check_periods`).
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a mapping with keys {list(_KEYS)}, got {type(data).__name__}")
    spec = check(SuiteData, data, where)
    if spec.overrides and "base" in spec.overrides:
        raise ValueError(f"{where}: overrides: 'base' would replace the scenario; name it in 'scenario' instead")
    try:
        scenario = resolve_scenario(spec.scenario)
        if spec.overrides:
            scenario = scenario.override(**spec.overrides)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    seeds = _seeds(spec.seeds, where)
    if spec.episodes is not None:
        if spec.episodes > len(seeds):
            raise ValueError(
                f"{where}: episodes: expected an integer in [1, {len(seeds)}] (the seeds given), got {spec.episodes!r}"
            )
        seeds = seeds[: spec.episodes]
    try:
        dt, u_max = check_settings(DT if spec.dt is None else spec.dt, U_MAX if spec.u_max is None else spec.u_max)
        obs_noise = parse_noise(0.0 if spec.obs_noise is None else spec.obs_noise)
        check_periods(scenario.duration, dt, len(seeds))
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    budget = None if spec.tv_budget is None else spec.tv_budget.max
    reason = "" if spec.tv_budget is None else spec.tv_budget.reason.strip()
    return Suite(spec.name, scenario, seeds, dt, u_max, obs_noise, budget, reason)


def load_suite(path: str | Path) -> Suite:
    """Read a suite file (``.yaml``, ``.yml`` or ``.json``)."""
    p = Path(path)
    data = read_data_file(p, "suite")
    return suite_from_data(data, where=f"suite file {str(p)!r}")


#: the shipped suites by name, in the leaderboard's order
SUITES: dict[str, Path] = {
    name: SUITE_DIR / f"{name}.yaml"
    for name in ("paper-nominal", "paper-perturbed", "randomized-test", "ood", "tracking-test", "realistic-test")
}
#: each test suite's validation twin: the same scenario on 100 validation seeds (tuning and
#: model selection use these, never the test seeds); the one-episode paper suites have none
VALIDATION_TWINS: dict[str, Path] = {
    name: SUITE_DIR / f"{name.removesuffix('-test')}-validation.yaml"
    for name in ("randomized-test", "ood", "tracking-test", "realistic-test")
}


#: the validation suite training scores its checkpoints on (seeds in VALIDATION_SEEDS)
VALIDATION_SUITE = SUITE_DIR / "randomized-validation.yaml"


def get_suite(name_or_path: str | Path) -> Suite:
    """A shipped suite by name, or a suite file by path; an unknown name lists the valid ones."""
    if isinstance(name_or_path, str) and name_or_path in SUITES:
        return load_suite(SUITES[name_or_path])
    twins = {p.stem: p for p in VALIDATION_TWINS.values()}
    if isinstance(name_or_path, str) and name_or_path in twins:  # a validation twin by name
        return load_suite(twins[name_or_path])
    p = Path(name_or_path)
    if p.suffix.lower() in (".yaml", ".yml", ".json"):
        return load_suite(p)
    raise ValueError(f"unknown suite {str(name_or_path)!r}; valid suites are {list(SUITES)} (or a YAML/JSON path)")


def check_training_seeds(seeds: Sequence[int] | range, what: str = "training seeds") -> None:
    """Refuse seeds that a test suite may use (any seed >= :data:`FIRST_TEST_SEED`).

    Raises:
        ValueError: naming the first offending seed.

    """
    if isinstance(seeds, range):  # its largest seed is at one end
        top = max(seeds[0], seeds[-1]) if len(seeds) else -1
        offending = top if top >= FIRST_TEST_SEED else None
    else:
        offending = next((s for s in seeds if s >= FIRST_TEST_SEED), None)
    if offending is not None:
        raise ValueError(f"{what}: seed {offending} is a test seed (>= {FIRST_TEST_SEED}); train and validate below it")


def check_test_seeds(seeds: Sequence[int], what: str = "suite") -> None:
    """Refuse training and validation seeds in a suite that scores policies (the leaderboard's
    test suites): every seed must be >= :data:`FIRST_TEST_SEED`.

    Raises:
        ValueError: naming the first offending seed and the range it belongs to.

    """
    offending = next((s for s in seeds if s < FIRST_TEST_SEED), None)
    if offending is not None:
        kind = "validation" if offending in VALIDATION_SEEDS else "training"
        raise ValueError(
            f"{what}: seed {offending} is a {kind} seed; a test suite's seeds must be >= {FIRST_TEST_SEED} "
            "(score on a validation twin with astsmc-tune, not on the leaderboard)"
        )
