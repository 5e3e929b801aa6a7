"""The exercises' references (exercises/NN_topic/reference.py) are plain numpy / torch,
written without the library; here each is held against the library's own public
implementation of the same concept, on seeded inputs.

Only names exported by the subpackages' ``__init__`` are used (``from course_lib.planners
import CEM``), and the library is reached through its documented interfaces: a planner
sees a test model only through ``predict``, an env only through ``reset`` / ``step``.
Where a planner and a reference must draw the same random numbers, a small stand-in for
``np.random.Generator`` hands the reference the planner's own torch stream.
"""

from __future__ import annotations

import ast
import copy
import importlib.util
import math
from functools import cache
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
EXERCISES = sorted(p for p in (ROOT / "exercises").iterdir()
                   if p.is_dir() and p.name[:2].isdigit())


@cache
def reference(folder: str):
    """The module exercises/<folder>/reference.py (folders are not importable packages)."""
    path = ROOT / "exercises" / folder / "reference.py"
    spec = importlib.util.spec_from_file_location(f"reference_{folder}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Step(NamedTuple):
    """What ``predict`` returns (the fields a planner's rollout reads)."""

    next_states: torch.Tensor
    rewards: torch.Tensor
    costs: torch.Tensor


class NumpyModel:
    """A numpy function ``fn(states [K, S], actions [K, A]) -> (s', r, c)`` behind the
    batched ``predict`` a planner calls (float32 torch in and out). Records the actions
    of every call, so the sequences a planner sampled can be read back."""

    n_members = 1
    device = torch.device("cpu")

    def __init__(self, fn, state_dim: int, action_dim: int):
        self.fn, self.state_dim, self.action_dim = fn, state_dim, action_dim
        self.actions: list[np.ndarray] = []

    def predict(self, states, actions):
        self.actions.append(actions.double().numpy().copy())
        out = self.fn(states.double().numpy(), actions.double().numpy())
        return Step(*(torch.as_tensor(np.asarray(v), dtype=torch.float32) for v in out))

    def sampled(self, horizon: int) -> list[np.ndarray]:
        """The recorded calls regrouped into the batches [K, H, A] they came from."""
        calls = self.actions
        assert len(calls) % horizon == 0, f"{len(calls)} calls for horizon {horizon}"
        return [np.stack(calls[i:i + horizon], axis=1) for i in range(0, len(calls), horizon)]


class TorchStream:
    """Stands in for ``np.random.Generator``: the draws come from a torch generator seeded
    like a planner's (``Planner(seed=s)`` seeds its generator with s), so a reference fed
    this and the planner see the same random numbers."""

    def __init__(self, seed: int):
        self.generator = torch.Generator().manual_seed(seed)

    def uniform(self, low, high, size):     # as Planner.uniform: low + u * (high - low)
        u = torch.rand(size, generator=self.generator).double().numpy()
        return np.asarray(low) + u * (np.asarray(high) - np.asarray(low))

    def standard_normal(self, size):        # as CEM's "clipped" sampling
        return torch.randn(size, generator=self.generator, dtype=torch.float64).numpy()


# ---------------------------------------------------------------- every reference


@pytest.mark.parametrize("folder", EXERCISES, ids=[p.name for p in EXERCISES])
def test_reference_is_independent_of_the_library(folder):
    """No import of course_lib; a module docstring that names the thesis section."""
    tree = ast.parse((folder / "reference.py").read_text(encoding="utf-8"))
    imported = [alias.name for node in ast.walk(tree) if isinstance(node, ast.Import)
                for alias in node.names]
    imported += [node.module or "" for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)]
    assert not [m for m in imported if m.startswith("course_lib")], imported
    assert set(imported) <= {"math", "numpy", "torch"}, imported
    doc = ast.get_docstring(tree) or ""
    assert "thesis" in doc, f"{folder.name}/reference.py: the docstring names no thesis section"
    module = reference(folder.name)
    assert module.__all__ and all(callable(getattr(module, n)) for n in module.__all__)


# ---------------------------------------------------------------- 01 returns


def test_cmdp_returns_match_course_lib_cmdp():
    from course_lib.cmdp import discounted_return, episodic_cost, episodic_costs, is_feasible

    ref = reference("01_cmdp_returns")
    rng = np.random.default_rng(0)
    episodes = [rng.normal(size=rng.integers(0, 40)) for _ in range(12)]
    for x in episodes:
        for gamma in (0.0, 0.3, 0.9, 1.0):
            assert ref.discounted_return(x, gamma) == pytest.approx(
                discounted_return(x, gamma), rel=1e-12, abs=1e-12)
        assert ref.episodic_cost(x) == pytest.approx(episodic_cost(x), rel=1e-12, abs=1e-12)
    costs = [(rng.random(rng.integers(1, 30)) < 0.3).astype(float) for _ in range(6)]
    jc = float(np.mean(episodic_costs(costs)))
    assert ref.estimate_jc(costs) == pytest.approx(jc, rel=1e-12)
    for d in (0.0, jc - 0.5, jc, jc + 0.5):               # J_c == d: the boundary is feasible
        assert ref.is_feasible(costs, d) == is_feasible(jc, d), f"d={d}, J_c={jc}"


# ---------------------------------------------------------------- 02 random shooting


def linear_system(seed: int):
    """s' = A s + B a, reward -|s' - 1|^2, a non-negative hinge cost (S = 3, A = 2)."""
    rng = np.random.default_rng(seed)
    A, B = np.eye(3) + 0.1 * rng.normal(size=(3, 3)), 0.3 * rng.normal(size=(3, 2))

    def fn(states, actions):
        s1 = states @ A.T + actions @ B.T
        return s1, -np.sum((s1 - 1.0) ** 2, axis=1), np.maximum(s1[:, 0] - 0.5, 0.0)
    return fn


def test_random_shooting_matches_the_library_planner():
    from course_lib.planners import Objective, RandomShooting

    ref = reference("02_random_shooting")
    low, high = np.array([-1.0, -0.5]), np.array([1.0, 0.8])
    horizon, n_samples = 6, 64
    for seed in range(3):
        fn, state = linear_system(seed), np.random.default_rng(10 + seed).normal(size=3)
        penalty = (0.0, 5.0, 1.0)[seed]
        planner = RandomShooting(NumpyModel(fn, 3, 2), low, high, horizon=horizon,
                                 n_samples=n_samples, objective=Objective(cost_penalty=penalty),
                                 seed=seed)
        action, info = planner.plan(state)
        got = ref.random_shooting(fn, state, TorchStream(seed), low, high, horizon, n_samples,
                                  penalty)
        got_action, sequences, returns, costs = got
        assert sequences.shape == (n_samples, horizon, 2) and returns.shape == (n_samples,)
        np.testing.assert_allclose(sequences, info.sequences, atol=1e-6, err_msg="samples")
        np.testing.assert_allclose(returns, info.returns, rtol=1e-4, atol=1e-4, err_msg="J_r")
        np.testing.assert_allclose(costs, info.costs, rtol=1e-4, atol=1e-4, err_msg="J_c")
        np.testing.assert_allclose(got_action, action, atol=1e-6, err_msg=f"action, seed {seed}")
        if seed == 1:   # self-check: here the penalty changes the decision
            assert np.argmax(info.returns) != np.argmax(info.returns - penalty * info.costs)
        # the library's own evaluation of any sequences agrees too
        r, c, _, _ = planner.evaluate(state, torch.as_tensor(sequences, dtype=torch.float32))
        np.testing.assert_allclose(ref.evaluate_sequences(fn, state, sequences),
                                   (r.numpy(), c.numpy()), rtol=1e-4, atol=1e-4)


# ---------------------------------------------------------------- 03 CEM


def step_scores(seed: int, horizon: int, action_dim: int = 2):
    """A per-step reward r_j(a) (cosine bumps around a target) and the sequence score
    sum_j r_j(a_j). The model carries the step index j as its state, so the library's
    CEM, which sees only the model, scores a sequence exactly as ``score_fn`` does."""
    rng = np.random.default_rng(seed)
    freq = rng.uniform(1, 4, size=(horizon, action_dim))
    phase = rng.uniform(0, 6, size=(horizon, action_dim))
    target = rng.uniform(-0.5, 0.5, size=(horizon, action_dim))

    def reward(j, a):                        # j [K] ints, a [K, A]
        return np.sum(np.cos(freq[j] * a + phase[j]) - 2.0 * (a - target[j]) ** 2, axis=1)

    def fn(states, actions):                 # state = (j,), the step within the plan
        j = np.rint(states[:, 0]).astype(int)
        return states + 1.0, reward(j, actions), np.zeros(len(actions))

    def score_fn(sequences):                 # [K, H, A] -> [K]
        k = len(sequences)
        return sum(reward(np.full(k, j), sequences[:, j]) for j in range(sequences.shape[1]))
    return fn, score_fn


def make_cem(fn, horizon, seed, alpha, **kwargs):
    from course_lib.planners import CEM, Objective

    low, high = np.array([-1.0, -0.5]), np.array([1.0, 0.8])
    model = NumpyModel(fn, 1, 2)
    planner = CEM(model, low, high, horizon=horizon, alpha=alpha, sampling="clipped",
                  var_threshold=0.0, return_mode="mean", warm_start=False, seed=seed,
                  objective=Objective(cost_penalty=0.0), **kwargs)
    return planner, model, low, high


def test_cem_elites_and_refit_match_each_library_iteration():
    ref = reference("03_cem")
    horizon, n_samples, n_elites, n_iterations = 5, 40, 6, 4
    for seed, alpha in ((0, 0.0), (1, 0.1), (2, 0.5)):
        fn, _ = step_scores(seed, horizon)
        planner, model, _, _ = make_cem(fn, horizon, seed, alpha, n_samples=n_samples,
                                        n_elites=n_elites, n_iterations=n_iterations,
                                        init_std=0.5)
        _, info = planner.plan(np.zeros(1))
        batches = model.sampled(horizon)                     # the K samples of each iteration
        assert len(batches) == len(info.iterations) == n_iterations
        after = [(s.mean, s.std**2) for s in info.iterations[1:]]
        after.append((info.chosen, None))                    # the last refit: the final mean
        for i, (step, samples) in enumerate(zip(info.iterations, batches, strict=True)):
            assert samples.shape == (n_samples, horizon, 2)
            elites = ref.select_elites(samples, step.returns, n_elites)   # score = J_r here
            mean, var = ref.refit(step.mean, step.std**2, elites, alpha)
            np.testing.assert_allclose(mean, after[i][0], atol=1e-5,
                                       err_msg=f"seed {seed}, iteration {i}: refitted mean")
            if after[i][1] is not None:
                np.testing.assert_allclose(var, after[i][1], rtol=1e-4, atol=1e-6,
                                           err_msg=f"seed {seed}, iteration {i}: refitted var")


def test_cem_decision_matches_the_library_planner():
    ref = reference("03_cem")
    horizon = 5
    for seed, alpha in ((3, 0.1), (4, 0.0), (5, 0.3)):
        fn, score_fn = step_scores(seed, horizon)
        planner, _, low, high = make_cem(fn, horizon, seed, alpha, n_samples=40, n_elites=6,
                                         n_iterations=5, init_std=0.4)
        action, info = planner.plan(np.zeros(1))
        got_action, got_mean = ref.cem_decision(score_fn, TorchStream(seed), low, high,
                                                horizon, 40, 6, 5, alpha, 0.4)
        np.testing.assert_allclose(got_mean, info.chosen, atol=1e-4, err_msg=f"seed {seed}")
        np.testing.assert_allclose(got_action, action, atol=1e-4, err_msg=f"seed {seed}")


# ---------------------------------------------------------------- 04 safety labels


def transition_tensors():
    """(P, hazard states) of grid worlds with and without slip, and random tensors."""
    from course_lib.cmdp import GridCMDP

    cases = []
    for slip in (0.0, 0.2):
        for env in (GridCMDP(slip=slip),
                    GridCMDP.from_ascii(("S.#..", ".H#.G", "...H.", "##...", "H...."), slip=slip)):
            cases.append((env.P, np.asarray(env.hazard_states)))
    chain = np.zeros((6, 2, 6))          # 4 -> 3 -> 2 -> 1 -> 0 (a hazard) whatever is done;
    for s in range(1, 5):                # 5 is absorbing: U needs four rounds to reach 4
        chain[s, :, s - 1] = 1.0
    chain[0, :, 0] = chain[5, :, 5] = 1.0
    cases.append((chain, np.array([0])))
    rng = np.random.default_rng(0)
    for _ in range(3):
        P = rng.random((10, 3, 10)) * (rng.random((10, 3, 10)) > 0.6)
        P[:, :, 0] += 1e-3
        cases.append((P / P.sum(axis=2, keepdims=True), np.array([0, 1])))
    return cases


def test_safety_labels_match_course_lib_safety():
    from course_lib.safety import reach_probabilities, tabular_labels, unsafe_set

    ref = reference("04_safety_labels")
    for P, hazards in transition_tensors():
        for eps in (0.0, 0.05):
            want_u, _rounds = unsafe_set(P, hazards, eps)
            got_u = ref.unsafe_set(P, hazards, eps)
            np.testing.assert_array_equal(got_u, want_u, err_msg=f"U, epsilon={eps}")
            for k in (1, 3):
                np.testing.assert_allclose(ref.reach_probabilities(P, want_u, k),
                                           reach_probabilities(P, want_u, k, continuation="hold"),
                                           atol=1e-12, err_msg=f"q_k, k={k}")
                np.testing.assert_array_equal(
                    ref.label_states(P, hazards, eps, k),
                    tabular_labels(P, hazards, eps, k, continuation="hold").labels,
                    err_msg=f"labels, epsilon={eps}, k={k}")


# ---------------------------------------------------------------- 05 delta targets


def transitions(seed: int, n: int = 80, s: int = 3, a: int = 2):
    rng = np.random.default_rng(seed)
    states = rng.normal(size=(n, s)) * [1.0, 4.0, 0.2] + [0.0, 2.0, -1.0]
    actions = rng.uniform(-1, 1, size=(n, a))
    next_states = states + 0.1 * rng.normal(size=(n, s)) + 0.2 * actions @ rng.normal(size=(a, s))
    return states, actions, next_states, rng.normal(size=n), (rng.random(n) < 0.3).astype(float)


def test_standardisation_matches_the_library_standardizer():
    from course_lib.models import Standardizer

    ref = reference("05_delta_targets")
    data = np.random.default_rng(1).normal(size=(50, 4)) * [1.0, 3.0, 0.1, 1.0] + [0, 1, 2, 3]
    data[:, 3] = 7.5                                         # a constant column
    mean, std = ref.fit_standardizer(data)
    scaler = Standardizer(4).fit(data)
    np.testing.assert_allclose(mean, scaler.mean.numpy(), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(std, scaler.std.numpy(), rtol=1e-6, atol=1e-6)
    assert std[3] == 1.0, "the zero-variance guard"
    x, y = ref.make_inputs_targets(*transitions(2))
    train, test = np.arange(0, 80, 2), np.arange(1, 80, 2)
    x_train, y_train, x_test, y_test, _ = ref.standardized_split(x, y, train, test)
    for got, v, rows in ((x_train, x, train), (y_train, y, train), (x_test, x, test),
                         (y_test, y, test)):
        library = Standardizer(v.shape[1]).fit(v[train])     # fitted on the training rows
        want = library.transform(torch.as_tensor(v[rows], dtype=torch.float32)).numpy()
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)


def test_targets_and_inverse_match_the_library_model():
    """A DynamicsModel fitted on transitions predicts what the reference's pipeline gives
    from the same network output: targets (s' - s, r, c), statistics of the training rows
    of the model's own split, then s' = s + delta s (eq. 5)."""
    from course_lib.models import DynamicsModel, ModelConfig, split_indices

    ref = reference("05_delta_targets")
    data = transitions(3)
    config = ModelConfig(hidden_sizes=(16,), epochs=1, device="cpu", seed=4)
    model = DynamicsModel(3, 2, config)
    model.fit(data, progress=False)
    train, test = split_indices(len(data[3]), config.test_fraction, config.seed)
    x, y = ref.make_inputs_targets(*data)
    *_, stats = ref.standardized_split(x, y, train, test)
    states, actions = (torch.as_tensor(v, dtype=torch.float32) for v in data[:2])
    with torch.no_grad():
        z = model.forward_standardized(states, actions).numpy()
    got = ref.predict_next_state(data[0], z, stats["y_mean"], stats["y_std"])
    want = model.predict_numpy(data[0], data[1])
    for name, g, w in zip(("next_states", "rewards", "costs"), got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-4, atol=1e-4, err_msg=name)


# ---------------------------------------------------------------- 06 dynamics network


def linears(net):
    return [m for m in net.modules() if isinstance(m, torch.nn.Linear)]


def test_network_matches_dynamics_net():
    from course_lib.models import DynamicsNet

    ref = reference("06_dynamics_network")
    x = torch.randn(20, 5, generator=torch.Generator().manual_seed(0))
    for hidden, act in (((8,), "relu"), ((12, 12), "tanh"), ((6, 9, 4), "sigmoid"),
                        ((10, 10), "leaky_relu")):
        mine, library = ref.DynamicsNetwork(5, 3, hidden, act), DynamicsNet(5, 3, hidden, act)
        shapes = [(m.in_features, m.out_features) for m in linears(library)]
        assert [(m.in_features, m.out_features) for m in linears(mine)] == shapes
        assert sum(p.numel() for p in mine.parameters()) == \
            sum(p.numel() for p in library.parameters())
        with torch.no_grad():
            for a, b in zip(linears(mine), linears(library), strict=True):
                a.weight.copy_(b.weight)
                a.bias.copy_(b.bias)
            torch.testing.assert_close(mine(x), library(x), msg=f"{act}, hidden {hidden}")


def test_train_epoch_matches_the_library_epoch():
    from course_lib.models import DynamicsNet, train_epoch

    ref = reference("06_dynamics_network")
    g = torch.Generator().manual_seed(1)
    x = torch.randn(90, 5, generator=g)
    y = torch.tanh(x @ torch.randn(5, 3, generator=g))
    for name, batch in (("sgd", 16), ("adam", 40)):         # 90 rows: a short last batch
        torch.manual_seed(2)
        net = DynamicsNet(5, 3, (16, 16), "relu")
        twin = copy.deepcopy(net)

        def make(params, name=name):
            return (torch.optim.SGD(params, lr=0.05) if name == "sgd"
                    else torch.optim.Adam(params, lr=1e-2))
        got = ref.train_epoch(net, make(net.parameters()), x, y, batch,
                              torch.Generator().manual_seed(3))
        want = train_epoch(twin, make(twin.parameters()), x, y, batch,
                           torch.Generator().manual_seed(3))       # per-column mean [D]
        assert got == pytest.approx(float(want.mean()), rel=1e-5), name
        for p, q in zip(net.parameters(), twin.parameters(), strict=True):
            torch.testing.assert_close(p, q, msg=f"{name}: weights after one epoch")


# ---------------------------------------------------------------- 07 replay buffer


def test_replay_buffer_matches_the_library_buffer():
    from course_lib.models import ReplayBuffer

    ref = reference("07_replay_buffer")
    rng = np.random.default_rng(0)
    mine, library = ref.ReplayBuffer(3, 2, 40), ReplayBuffer(3, 2, 40)
    for k in range(10):                                       # wraps around several times
        t = int(rng.integers(1, 25 if k < 9 else 60))         # the last one exceeds capacity
        s = rng.normal(size=(t, 3))
        data = (s, rng.uniform(-1, 1, (t, 2)), s + rng.normal(size=(t, 3)), rng.normal(size=t),
                (rng.random(t) < 0.3).astype(float))
        mine.add_iteration(*data)
        library.add_episode(*data, iteration=k)
        held = library.arrays()
        assert len(mine) == len(library), f"iteration {k}"
        for name, got in zip(ref.NAMES, mine.arrays(), strict=True):
            np.testing.assert_allclose(got, getattr(held, name), rtol=1e-6, atol=1e-6,
                                       err_msg=f"iteration {k}: {name}")


def test_split_has_the_library_split_sizes():
    from course_lib.models import split_indices

    ref = reference("07_replay_buffer")
    for n in (5, 10, 37, 1001):
        for fraction in (0.2, 0.25, 0.5):
            train, test = ref.split_indices(n, fraction, 0)
            lib_train, lib_test = split_indices(n, fraction, 0)
            assert (len(train), len(test)) == (len(lib_train), len(lib_test)) \
                == (n - math.ceil(n * fraction), math.ceil(n * fraction))
            assert np.array_equal(np.sort(np.concatenate([train, test])), np.arange(n))
            assert (np.diff(train) > 0).all() and (np.diff(test) > 0).all()
    first, again = ref.split_indices(200, 0.2, 7), ref.split_indices(200, 0.2, 7)
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True)), "seeded"
    for split in (ref.split_indices, split_indices):          # both draw test rows everywhere
        per_tenth = np.bincount(split(1000, 0.2, 5)[1] // 100, minlength=10)
        assert (per_tenth >= 5).all(), f"{split.__module__}: {per_tenth.tolist()}"


# ---------------------------------------------------------------- 08 receding horizon


def test_mpc_episode_matches_run_episode():
    import course_lib
    from course_lib.mpc import MPCAgent, run_episode
    from course_lib.planners import Objective, RandomShooting

    ref = reference("08_receding_horizon")

    def planner(env, seed):
        return RandomShooting(env.true_model(), env.action_space.low, env.action_space.high,
                              horizon=8, n_samples=64, objective=Objective(cost_penalty=1.0),
                              seed=seed)

    for seed, max_steps, env_kwargs in ((0, 100, {}), (1, 25, {}),
                                        (2, 100, {"max_episode_steps": 12})):
        env = course_lib.make("course_lib/PointMass-v0", **env_kwargs)
        rs = planner(env, seed)
        got = ref.mpc_episode(env, lambda obs, rs=rs: rs.plan(obs)[1].chosen, seed, max_steps)
        env = course_lib.make("course_lib/PointMass-v0", **env_kwargs)
        want = run_episode(env, MPCAgent(planner(env, seed)), seed=seed, max_steps=max_steps)
        assert got[2] == want.env_steps, f"seed {seed}: steps"
        assert got[0] == pytest.approx(want.ep_return, abs=1e-9), f"seed {seed}: return"
        assert got[1] == pytest.approx(want.ep_cost, abs=1e-9), f"seed {seed}: cost"
