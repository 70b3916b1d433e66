"""How far apart two success rates are, by the test that fits how the cells were run.

A cell trained with several seeds is reported pooled: its successes summed over the seeds' episodes (every seed is
evaluated on the same episodes, so this is the mean rate), next to each seed's own value and their spread.

Every checkpoint of a study is evaluated on the same scenes (episode i of a split is the scene of evaluation seed
+ i), and outcomes on one scene correlate between seeds, so a cell's pooled episodes are not independent draws and
Fisher's test on pooled counts overstates its certainty. Two policies of one task × level × split are compared:

- **by scene** (``p_scene``) where both were evaluated on the same scenes: per scene the difference of their
  success (each averaged over its seeds), and the exact sign-flip test of the sum of those differences — the
  probability, were the two exchangeable on every scene, of a sum at least as far from 0 (with one seed a side it is
  the exact McNemar test);
- **by seed** (``p_seeds``, Welch's t test on the seeds' success rates) where both sides have at least two seeds:
  what another training would change, which a test over scenes cannot see;
- by **Fisher's exact test** on the pooled counts (``p_fisher``) only where the scenes differ.

``p`` is the largest p of the tests that apply. With at least two seeds a side, p below ``SIGNIFICANCE`` is a
*clear* difference (``verdict`` "clear"). With one seed on a side it only says that these checkpoints differ on these
scenes, not that another training would differ as much (``verdict`` "checkpoints"); above it, "unresolved". Every
comparison states how many seeds each side has. Pure functions of :class:`~lerobot_vgdp.study.report.CellResult`
lists.
"""

import math
import statistics
from collections import Counter, defaultdict
from dataclasses import replace
from itertools import combinations

from scipy import stats

from lerobot_vgdp.study.layout import policy_and_noise

SIGNIFICANCE = 0.05  # the p below which a difference counts as clear


def fisher_exact_p(successes_a: int, episodes_a: int, successes_b: int, episodes_b: int) -> float:
    """Two-sided p-value of Fisher's exact test of the 2×2 table (successes and failures of a and of b)."""
    total_success = successes_a + successes_b
    total = episodes_a + episodes_b

    def probability(k: int) -> float:  # hypergeometric: k of the successes fall on a
        return math.comb(episodes_a, k) * math.comb(episodes_b, total_success - k) / math.comb(total, total_success)

    low, high = max(0, total_success - episodes_b), min(episodes_a, total_success)
    observed = probability(successes_a)
    p = sum(q for k in range(low, high + 1) if (q := probability(k)) <= observed * (1 + 1e-9))
    return min(1.0, p)


def sign_flip_p(differences: list[int]) -> float:
    """Exact two-sided p of the sign-flip test of integer per-scene differences: the share of the 2^n sign patterns
    whose sum is at least as far from 0 as the observed one (the distribution is built by convolution, not by
    enumeration)."""
    distribution = Counter({0: 1})
    for value in map(abs, differences):
        if value:
            shifted = Counter()
            for total, count in distribution.items():
                shifted[total + value] += count
                shifted[total - value] += count
            distribution = shifted
    observed = abs(sum(differences))
    patterns = sum(distribution.values())
    return sum(count for total, count in distribution.items() if abs(total) >= observed) / patterns


def welch_p(rates_a: list[float], rates_b: list[float]) -> float:
    """Two-sided p of Welch's t test of two lists of seed success rates (each at least two seeds); two spreads of 0
    give 1 for equal means and 0 otherwise."""
    squared_errors = [statistics.variance(rates) / len(rates) for rates in (rates_a, rates_b)]
    difference = statistics.fmean(rates_a) - statistics.fmean(rates_b)
    if sum(squared_errors) == 0:
        return 1.0 if difference == 0 else 0.0
    freedom = sum(squared_errors) ** 2 / sum(e ** 2 / (len(r) - 1) for e, r in zip(squared_errors, (rates_a, rates_b),
                                                                                   strict=True))
    return float(2 * stats.t.sf(abs(difference) / math.sqrt(sum(squared_errors)), freedom))


def _successes(cell) -> int:
    return round(cell.pc_success * cell.n_episodes / 100)


def pool_seeds(results: list, base_seed: int | None) -> tuple[list, list[dict]]:
    """(one result per policy × task × level × split with its seeds' episodes pooled, a row per cell measured with
    more than one seed: each seed's success, their mean, population std, min and max). ``base_seed`` names the
    seed of results whose ``seed`` is None."""
    pooled, rows = [], []
    for (policy, task, level, split), cells in _by_cell(results).items():
        episodes = sum(cell.n_episodes for cell in cells)
        rate = sum(cell.pc_success * cell.n_episodes for cell in cells) / episodes
        pooled.append(replace(cells[0], pc_success=rate, n_episodes=episodes, seed=None, outcomes=()))
        if len(cells) > 1:
            values = {str(base_seed if cell.seed is None else cell.seed): cell.pc_success for cell in cells}
            rows.append({"policy": policy, "task": task, "level": level, "split": split, "per_seed": values,
                         "mean": statistics.fmean(values.values()), "std": statistics.pstdev(values.values()),
                         "min": min(values.values()), "max": max(values.values()),
                         "episodes_per_seed": sorted({cell.n_episodes for cell in cells})})
    return pooled, rows


def _by_cell(results: list) -> dict[tuple, list]:
    groups: dict[tuple, list] = defaultdict(list)
    for result in results:
        groups[(result.policy, result.task, result.level, result.split)].append(result)
    return groups


def _same_scenes(cells_a: list, cells_b: list) -> bool:
    """Whether every seed of both sides was evaluated on the same recorded scenes, episode for episode."""
    cells = [*cells_a, *cells_b]
    return (all(cell.outcomes and cell.eval_seed is not None for cell in cells)
            and len({(cell.eval_seed, len(cell.outcomes)) for cell in cells}) == 1)


def compare(cells_a: list, cells_b: list) -> dict:
    """The tests of two policies' seed cells of one task × level × split (see the module docstring)."""
    sides = (cells_a, cells_b)
    counts = [(sum(_successes(c) for c in cells), sum(c.n_episodes for c in cells)) for cells in sides]
    result = {"success": [100 * successes / episodes for successes, episodes in counts],
              "episodes": [episodes for _, episodes in counts], "seeds": [len(cells_a), len(cells_b)]}
    if _same_scenes(cells_a, cells_b):
        successes_a, successes_b = ([sum(scene) for scene in zip(*(c.outcomes for c in cells), strict=True)]
                                    for cells in sides)
        # each scene's difference of the two mean successes, in units of 1 / (seeds_a × seeds_b)
        result["p_scene"] = sign_flip_p([len(cells_b) * a - len(cells_a) * b
                                         for a, b in zip(successes_a, successes_b, strict=True)])
    else:
        result["p_fisher"] = fisher_exact_p(*counts[0], *counts[1])
    if len(cells_a) > 1 and len(cells_b) > 1:
        result["p_seeds"] = welch_p([c.pc_success for c in cells_a], [c.pc_success for c in cells_b])
    result["p"] = max(result.get(key, 0.0) for key in ("p_scene", "p_fisher", "p_seeds"))
    resolved = result["p"] < SIGNIFICANCE
    result["verdict"] = "unresolved" if not resolved else "clear" if min(result["seeds"]) > 1 else "checkpoints"
    return result


VERDICTS = {"clear": "a clear difference", "unresolved": "not resolved by these episodes",
            "checkpoints": "clear for these checkpoints, but one side has one training seed"}


def comparison_method(comparison: dict) -> str:
    """The tests behind a comparison's ``p``, and the seeds of each side, in words."""
    names = [name for key, name in (("p_scene", "paired by scene"), ("p_fisher", "Fisher, independent scenes"),
                                    ("p_seeds", "Welch on the seeds")) if key in comparison]
    seeds = comparison["seeds"]
    return f"{seeds[0]} vs {seeds[1]} seed{'s' if max(seeds) > 1 else ''}, {' + '.join(names)}"


def pairwise_tests(results: list) -> list[dict]:
    """:func:`compare` for every pair of policies of one task × level × split with the same depth noise, from the
    cells of each seed (not the pooled ones)."""
    by_task_cell: dict[tuple, dict[str, list]] = defaultdict(dict)
    for (policy, task, level, split), cells in _by_cell(results).items():
        by_task_cell[(task, level, split)][policy] = cells
    tests = []
    for (task, level, split), policies in sorted(by_task_cell.items()):
        for a, b in combinations(sorted(policies), 2):
            if policy_and_noise(a)[1] == policy_and_noise(b)[1]:
                tests.append({"task": task, "level": level, "split": split, "policies": [a, b],
                              **compare(policies[a], policies[b])})
    return tests
