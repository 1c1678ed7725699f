"""The FormationEnv docstring is the spec: its observation table must match the real spaces.

The symbol table and the observation table are parsed from ``FormationEnv.__doc__``; slice and
bound expressions are evaluated with the agent's public ``AgentSpec`` values and compared with
``env.obs_slices`` and ``observation_space(agent).low/high`` for several scenarios.
"""

from __future__ import annotations

import ast
import math
import re

import numpy as np
import pytest

from formation_marl.configio import from_mapping
from formation_marl.envs import formation_v0
from formation_marl.envs.formation_env import OBS_BLOCKS, FormationEnv
from formation_marl.sim.config import ScenarioConfig


def _tables(doc: str) -> list[list[list[str]]]:
    """All pipe tables of ``doc`` as lists of rows of stripped cells (separator rows dropped)."""
    tables, cur = [], []
    for line in doc.splitlines():
        s = line.strip()
        if s.startswith("|") and s.endswith("|"):
            cells = [c.strip() for c in s[1:-1].split("|")]
            if not all(re.fullmatch(r"-+", c) for c in cells):
                cur.append(cells)
        elif cur:
            tables.append(cur)
            cur = []
    if cur:
        tables.append(cur)
    return tables


def _table(header: list[str]) -> list[list[str]]:
    for t in _tables(FormationEnv.__doc__):
        if t[0] == header:
            return t[1:]
    raise AssertionError(f"no table with header {header} in the FormationEnv docstring")


_ALLOWED_NODES = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Constant, ast.Name, ast.Load,
                  ast.Add, ast.Sub, ast.Mult, ast.Div, ast.USub, ast.UAdd)


def _eval(expr: str, names: dict[str, float]) -> float:
    tree = ast.parse(expr.strip(), mode="eval")
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED_NODES):
            raise AssertionError(f"unsupported syntax in doc expression {expr!r}")
        if isinstance(node, ast.Name) and node.id not in names:
            raise AssertionError(f"unknown symbol {node.id!r} in doc expression {expr!r}")
    return eval(compile(tree, "<doc>", "eval"), {"__builtins__": {}}, dict(names))


def _eval_list(cell: str, names: dict[str, float]) -> list[float]:
    """``"a, b"`` -> [a, b]; ``"(a, b)*K"`` -> [a, b] repeated K times."""
    m = re.fullmatch(r"\((.*)\)\s*\*\s*(\w+)", cell)
    if m:
        inner = _eval_list(m.group(1), names)
        return inner * int(_eval(m.group(2), names))
    return [_eval(part, names) for part in cell.split(",")]


def _namespace(env, agent) -> dict[str, float]:
    spec = env.agent_spec(agent)
    base = {"n_rays": spec.n_rays, "n_followers": len(env.possible_agents), "pi": math.pi,
            "max_v_max": max(env.agent_spec(a).v_max for a in env.possible_agents),
            "max_w_max": max(env.agent_spec(a).w_max for a in env.possible_agents),
            "b": spec.robot.b, "r": spec.robot.r,
            "r_d": spec.r_d}
    for symbol, value in _table(["symbol", "value"]):
        base[symbol] = _eval(value, base)
    return base


def _scenario(n_followers: int, n_rays: int, fov: float = 360.0, preset: str = "paper_sim"):
    followers = [dict(l=1.0 + 0.3 * i, beta=-1.0 + 0.6 * i, v_max=0.6 + 0.2 * i,
                      w_max=1.0 + 0.1 * (i % 2),
                      initial_pose=[-1.0 - 0.7 * i, 2.0 - 1.1 * i, 0.1 * i])
                 for i in range(n_followers)]
    return from_mapping(ScenarioConfig, dict(
        name="doc", followers=followers, sensor=dict(n_rays=n_rays, fov_deg=fov),
        robot=dict(preset=preset, tau_max=2.0), max_cycles=20,
        obstacles=[dict(shape="circle", position=[2.0, 0.0], radius=0.4)]))


SCENARIOS = {
    "1 follower, 8 rays": _scenario(1, 8),
    "2 followers, 32 rays": _scenario(2, 32),
    "4 followers, 5 rays, 120 deg": _scenario(4, 5, 120.0),
    "3 followers, experiment robot": _scenario(3, 12, preset="paper_experiment"),
}


def test_doc_tables_are_present_and_name_every_block():
    rows = _table(["name", "slice", "unit", "low", "high"])
    assert [r[0] for r in rows] == list(OBS_BLOCKS)
    symbols = [r[0] for r in _table(["symbol", "value"])]
    assert {"N", "K", "P", "V", "W", "Wc"} <= set(symbols)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_observation_table_matches_spaces(name):
    env = formation_v0.parallel_env(scenario=SCENARIOS[name])
    rows = _table(["name", "slice", "unit", "low", "high"])
    for agent in env.possible_agents:
        ns = _namespace(env, agent)
        space = env.observation_space(agent)
        assert space.dtype == np.float32
        end = 0
        for block, sl_text, unit, low, high in rows:
            start_s, stop_s = (p.strip() for p in sl_text.split(":"))
            start, stop = int(_eval(start_s, ns)), int(_eval(stop_s, ns))
            assert env.obs_slices[block] == slice(start, stop), block
            assert env.agent_spec(agent).obs_slices[block] == slice(start, stop)
            assert start == end, f"{block} does not start where the previous block ends"
            end = stop
            size = stop - start
            lo, hi = _eval_list(low, ns), _eval_list(high, ns)
            if len(lo) == 1:
                lo, hi = lo * size, hi * size
            assert len(lo) == len(hi) == size, block
            units = [u.strip() for u in unit.split(",")]
            assert len(units) in (1, size) or size % len(units) == 0, block
            np.testing.assert_allclose(space.low[start:stop], np.float32(lo), rtol=1e-6,
                                       err_msg=f"{name}: low of {block}")
            np.testing.assert_allclose(space.high[start:stop], np.float32(hi), rtol=1e-6,
                                       err_msg=f"{name}: high of {block}")
        assert end == space.shape[0] == env.agent_spec(agent).obs_size


def test_metadata_and_module_entry_points_match_doc():
    assert formation_v0.metadata["name"] == "formation_v0"
    assert formation_v0.metadata["render_modes"] == ["human", "rgb_array"]
    assert formation_v0.metadata["is_parallelizable"] is True
    doc = FormationEnv.__doc__
    for word in ("**Agents.**", "**Action space**", "**Observation space**", "**Rewards**",
                 "**Episode end.**", "**Infos**", "**Arguments**", "**Version history.**"):
        assert word in doc, word
    # every reward term and info key the code produces is named in the docstring
    from formation_marl.envs.formation_env import REWARD_TERMS

    for term in REWARD_TERMS:
        assert f"``{term} =" in doc, term
    env = formation_v0.parallel_env(scenario=SCENARIOS["2 followers, 32 rays"])
    _, infos = env.reset(seed=0)
    for key in infos["follower_0"]:
        assert f"``{key}``" in doc, key
