"""How far apart two success rates are: seeds pooled per cell, the spread across seeds, Fisher's exact test per pair.

A cell trained with several seeds is reported pooled: its successes summed over the seeds' episodes (every seed is
evaluated on the same episodes, so this is the mean rate), next to each seed's own value and their spread. Two
policies of one task × level × split are compared by Fisher's exact test (two-sided) on their pooled counts: the
probability, were both equally good, of counts at least as uneven as the measured ones. Pure functions of
:class:`~lerobot_vgdp.study.report.CellResult` lists.
"""

import math
import statistics
from collections import defaultdict
from dataclasses import replace
from itertools import combinations

from lerobot_vgdp.study.layout import policy_and_noise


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


def _successes(cell) -> int:
    return round(cell.pc_success * cell.n_episodes / 100)


def pool_seeds(results: list, base_seed: int | None) -> tuple[list, list[dict]]:
    """(one result per policy × task × level × split with its seeds' episodes pooled, a row per cell measured with
    more than one seed: each seed's success, their mean, population std, min and max). ``base_seed`` names the
    seed of results whose ``seed`` is None."""
    groups: dict[tuple, list] = defaultdict(list)
    for result in results:
        groups[(result.policy, result.task, result.level, result.split)].append(result)
    pooled, rows = [], []
    for (policy, task, level, split), cells in groups.items():
        episodes = sum(cell.n_episodes for cell in cells)
        rate = sum(cell.pc_success * cell.n_episodes for cell in cells) / episodes
        pooled.append(replace(cells[0], pc_success=rate, n_episodes=episodes, seed=None))
        if len(cells) > 1:
            values = {str(base_seed if cell.seed is None else cell.seed): cell.pc_success for cell in cells}
            rows.append({"policy": policy, "task": task, "level": level, "split": split, "per_seed": values,
                         "mean": statistics.fmean(values.values()), "std": statistics.pstdev(values.values()),
                         "min": min(values.values()), "max": max(values.values()),
                         "episodes_per_seed": sorted({cell.n_episodes for cell in cells})})
    return pooled, rows


def pairwise_tests(pooled: list) -> list[dict]:
    """Fisher's exact test for every pair of policies of one task × level × split with the same depth noise."""
    by_cell: dict[tuple, list] = defaultdict(list)
    for cell in pooled:
        by_cell[(cell.task, cell.level, cell.split)].append(cell)
    tests = []
    for (task, level, split), cells in sorted(by_cell.items()):
        for a, b in combinations(sorted(cells, key=lambda c: c.policy), 2):
            if policy_and_noise(a.policy)[1] != policy_and_noise(b.policy)[1]:
                continue
            tests.append({
                "task": task, "level": level, "split": split, "policies": [a.policy, b.policy],
                "success": [a.pc_success, b.pc_success], "episodes": [a.n_episodes, b.n_episodes],
                "p_fisher": fisher_exact_p(_successes(a), a.n_episodes, _successes(b), b.n_episodes),
            })
    return tests
