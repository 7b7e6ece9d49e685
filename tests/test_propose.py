"""next-design: the schedule, the critic's proposal on a task with a known best design, the
optimisers, fabrication constraints, infeasible designs, guard rails and determinism."""

import shutil

import numpy as np
import pytest
from conftest import assert_user_error, configure, run_cli

from coadapt_lab.episodes.episode import Episode
from coadapt_lab.errors import ProposalRefused
from coadapt_lab.learn.learner import Learner
from coadapt_lab.project.directory import init_project, open_project, start_design
from coadapt_lab.propose.cmaes import cmaes_maximise
from coadapt_lab.propose.constraints import Constraints
from coadapt_lab.propose.proposer import ProposalOptions, propose_next
from coadapt_lab.propose.pso import PSOSettings
from coadapt_lab.propose.schedule import initial_designs
from coadapt_lab.robots.support import check_support

# The synthetic task: a per-step reward that is known, 1 - mean squared distance of the front
# pair's parameters (scaled) to TARGET, less a small action cost. The lab varies only the
# front pair (the others stay original), as one would to keep a study small.
FREE = ("front_upper", "front_lower", "front_base_offset")
TARGET = np.array([0.5, 0.7, 0.3])
HELD = {
    "middle_upper": 0.325,
    "middle_lower": 0.325,
    "rear_upper": 0.325,
    "rear_lower": 0.325,
    "middle_base_offset": 0.0,
    "rear_base_offset": 0.0,
}


Q = ProposalOptions(strategy="q", optimizer="pso", exploration="random", fixed=HELD)


def free_part(space, vector):
    return space.to_unit(np.asarray(vector))[[space.names.index(n) for n in FREE]]


def true_value(space, vector):
    return 1.0 - float(np.mean((free_part(space, vector) - TARGET) ** 2))


def store_synthetic_episodes(project, design_id, vector, rng, n=2, n_steps=20):
    space = project.design_space
    for _ in range(n):
        actions = rng.uniform(-1, 1, (n_steps, 18)).astype(np.float32)
        rewards = true_value(space, vector) - 0.25 * np.mean(actions**2, axis=1)
        episode = Episode(
            observations=(0.01 * rng.normal(size=(n_steps + 1, 43))).astype(np.float32),
            actions=actions,
            rewards=rewards.astype(np.float32),
            terminated=True,
            truncated=False,
        )
        project.store.add_episode(design_id, episode)


def synthetic_history(project, n_manual=24, seed=0):
    """The five initial designs and `n_manual` random ones, each with episodes of the task."""
    rng = np.random.default_rng(seed)
    space = project.design_space
    vectors = [*initial_designs(space, project.seed, 5), *space.sample(rng, n_manual)]
    held = [space.names.index(n) for n in HELD]
    for vector in vectors[5:]:
        vector[held] = list(HELD.values())
    for i, vector in enumerate(vectors):
        design_id = start_design(
            project, dict(zip(space.names, map(float, vector))), "initial" if i < 5 else "manual"
        )
        store_synthetic_episodes(project, design_id, vector, rng)
    return vectors


def learning_project(project):
    return configure(
        project,
        # the same arithmetic on every machine: sac.compile = auto and matmul_precision = auto
        # choose by what this CPU does fast, and the critic these tests search must not depend on it
        sac__compile="off",
        sac__matmul_precision="float32",
        sac__hidden_size=64,
        sac__batch_size=64,  # the critic reaches the 128 batch's proposal (0.62 from the best) in 2/3 the time
        sac__lr=1e-3,
        sac__gamma=0.05,  # nearly a bandit: Q is about the step's reward
        schedule__n_initial_designs=5,
        schedule__population_training_after_designs=3,
        schedule__individual_updates_per_episode=0,
        schedule__population_updates_per_episode=40,
        schedule__episodes_initial_design=2,
        schedule__episodes_per_design=2,
        schedule__population_policy_episodes=0,  # the synthetic episodes are all trained on
        proposal__pso_particles=120,
        proposal__pso_iterations=40,
        proposal__min_episodes_to_exploit=10,
        # the synthetic task's best design is not a body that could carry itself: these tests
        # are about the search on the critic; the support check has its own tests below
        proposal__support_check=False,
    )


@pytest.fixture(scope="module")
def trained_template(tmp_path_factory):
    """A project whose population critic has learned the synthetic task (built once, ~16 s)."""
    root = tmp_path_factory.mktemp("trained") / "lab"
    with init_project(root, robot="daisy", seed=3, preset="quick") as project:
        project = learning_project(project)
        synthetic_history(project)
        Learner.open(project).catch_up()
        project.close()
    return root


@pytest.fixture
def trained(trained_template, tmp_path):
    shutil.copytree(trained_template, tmp_path / "lab")
    with open_project(tmp_path / "lab") as project:
        yield project


def test_the_first_five_designs_are_the_original_and_four_seeded_random_ones_that_stand(project, tmp_path):
    project = configure(project, schedule__n_initial_designs=5, schedule__episodes_initial_design=6)
    proposed, rng = [], np.random.default_rng(0)
    for _ in range(5):
        proposal = propose_next(project, ProposalOptions("q", "pso", "random"))
        store_synthetic_episodes(
            project, proposal.design_id, project.design_space.original().vector, rng, n=6
        )
        proposed.append(project.design_space.from_mapping(proposal.row.params).vector)
    assert np.allclose(proposed[0], project.design_space.original().vector)
    seeded = initial_designs(project.design_space, project.seed, 5)
    for vector, drawn in zip(proposed[1:], seeded[1:]):
        assert check_support(project.design_space.validate(vector), "daisy", 0.05).stands
        stands = check_support(project.design_space.validate(drawn), "daisy", 0.05).stands
        assert np.allclose(vector, drawn) == stands, "a seeded design is kept exactly when it stands"
    assert len({tuple(v) for v in proposed}) == 5
    assert all(d.origin == "initial" for d in project.store.designs())


@pytest.mark.slow  # its fixture trains the critic once for the module: about 20 s
def test_the_exploit_proposal_finds_the_known_best_design_and_beats_random(trained):
    space = trained.design_space
    proposal = propose_next(trained, Q)
    assert proposal.row.origin == "exploit" and proposal.row.status == "proposed"
    vector = space.from_mapping(proposal.row.params).vector
    distance = np.linalg.norm(free_part(space, vector) - TARGET)
    assert distance < 0.8, distance  # a random design lies about 1.5 away
    random_values = [true_value(space, v) for v in space.sample(np.random.default_rng(1), 200)]
    assert true_value(space, vector) > np.percentile(random_values, 75)  # better than 3 in 4 random
    assert proposal.row.predicted_objective is not None
    details = proposal.row.proposer
    assert details["strategy"] == "q" and details["n_start_states"] == 32
    assert details["history"] == sorted(details["history"])
    assert 1 <= len(details["alternatives"]) <= 3  # distinct designs only: a converged swarm has few
    for alternative in details["alternatives"]:
        other = space.from_mapping(alternative["params"]).vector
        assert np.linalg.norm(space.to_unit(other) - space.to_unit(vector)) > 0.1
    assert all(a["predicted_objective"] <= proposal.row.predicted_objective for a in details["alternatives"])
    assert current_design_is(trained, proposal.design_id)


def current_design_is(project, design_id):
    return project.store.current_design().id == design_id


def test_the_same_project_and_seed_give_the_same_proposal(trained, trained_template, tmp_path):
    shutil.copytree(trained_template, tmp_path / "twin")
    with open_project(tmp_path / "twin") as twin:
        a, b = propose_next(trained, Q), propose_next(twin, Q)
    assert a.row.params == b.row.params
    assert a.row.predicted_objective == pytest.approx(b.row.predicted_objective, abs=1e-6)


def test_after_an_exploitation_comes_an_exploration(trained):
    first = propose_next(trained, Q)
    store_synthetic_episodes(trained, first.design_id, np.zeros(9), np.random.default_rng(2))
    second = propose_next(trained, Q)
    assert (first.row.origin, second.row.origin) == ("exploit", "explore")
    assert second.row.proposer["strategy"] == "explore-random"


def test_novelty_search_moves_away_from_every_design_chosen_so_far(trained):
    vectors = np.array([trained.design_space.from_mapping(d.params).vector for d in trained.store.designs()])
    store_synthetic_episodes(
        trained, propose_next(trained, Q).design_id, np.zeros(9), np.random.default_rng(2)
    )
    novel = propose_next(trained, ProposalOptions("q", "pso", "novelty", fixed=HELD))
    space = trained.design_space
    scaled = space.to_unit(vectors)
    novel_scaled = space.to_unit(space.from_mapping(novel.row.params).vector)
    random_designs = space.sample(np.random.default_rng(3), 100)
    random_designs[:, [space.names.index(n) for n in HELD]] = list(HELD.values())
    random_scaled = space.to_unit(random_designs)
    nearest = np.linalg.norm(scaled - novel_scaled, axis=1).min()
    random_nearest = np.median(np.linalg.norm(random_scaled[:, None] - scaled[None], axis=2).min(axis=1))
    assert nearest > random_nearest


def test_cmaes_also_finds_the_known_best_design(trained):
    proposal = propose_next(trained, ProposalOptions("q", "cmaes", "random", fixed=HELD))
    vector = trained.design_space.from_mapping(proposal.row.params).vector
    assert np.linalg.norm(free_part(trained.design_space, vector) - TARGET) < 0.8
    assert proposal.row.proposer["optimizer"] == "cmaes"


def test_cmaes_finds_a_shifted_sphere_within_bounds():
    shift = np.linspace(-2, 2.5, 9)
    result = cmaes_maximise(
        lambda x: -np.sum((x - shift) ** 2, axis=1),
        np.full(9, -5.12),
        np.full(9, 5.12),
        PSOSettings(40, 150),
        np.random.default_rng(0),
    )
    assert np.max(np.abs(result.best - shift)) < 1e-2


def test_fixed_parameters_stay_fixed_and_the_rest_are_optimised(trained):
    proposal = propose_next(
        trained, ProposalOptions("q", "pso", "random", fixed={**HELD, "front_upper": 0.2})
    )
    assert proposal.row.params["front_upper"] == 0.2
    assert all(proposal.row.params[name] == value for name, value in HELD.items())
    # the search over the free parameters, judged on the critic it searched: the proposal beats
    # 500 random designs that hold the same values (how near the critic's best lies to the true
    # one along front_upper = 0.2, far from the data's best, varied between machines)
    from coadapt_lab.learn.learner import Learner
    from coadapt_lab.propose.objective import QObjective

    space = trained.design_space
    learner = Learner.open(trained)
    objective = QObjective(learner.agent.population, learner.replay.start_states()[0], space.to_unit)
    fixed = {**HELD, "front_upper": 0.2}
    randoms = np.array(
        [
            space.from_mapping(fixed, base=space.validate(v)).vector
            for v in space.sample(np.random.default_rng(2), 500)
        ]
    )
    chosen = space.from_mapping(proposal.row.params).vector
    assert objective(chosen[None])[0] > np.percentile(objective(randoms), 99)


def test_proposals_are_snapped_to_allowed_values_and_the_length_resolution(trained):
    stock = (0.2, 0.3, 0.45)
    project = configure(trained, allowed_values__front_upper=stock, proposal__length_resolution=0.005)
    proposal = propose_next(project, Q)
    params = proposal.row.params
    assert params["front_upper"] in stock
    for name in ("front_lower", "middle_upper", "rear_lower"):
        assert abs(params[name] / 0.005 - round(params[name] / 0.005)) < 1e-9
    assert "snapping_loss" in proposal.row.proposer
    for alternative in proposal.row.proposer["alternatives"]:
        assert alternative["params"]["front_upper"] in stock


def test_snapping_never_leaves_the_bounds(space):
    constraints = Constraints(space, {}, 0.07, {}, np.zeros((0, 9)), 0.0)
    snapped = constraints.snap(space.sample(np.random.default_rng(0), 500))
    assert np.all(snapped >= space.low - 1e-12) and np.all(snapped <= space.high + 1e-12)


def test_infeasible_designs_are_never_proposed_again_nor_anything_near_them(trained):
    first = propose_next(trained, Q)
    trained.store.set_design_status(first.design_id, "infeasible", "could not stand")
    second = propose_next(trained, Q)
    space = trained.design_space
    a = space.to_unit(space.from_mapping(first.row.params).vector)
    b = space.to_unit(space.from_mapping(second.row.params).vector)
    assert second.row.origin == "exploit"  # the infeasible exploitation's slot is proposed again
    assert np.linalg.norm(a - b) >= trained.config.proposal.infeasible_distance


def test_a_proposal_without_episodes_is_returned_again_unless_replaced(trained):
    first = propose_next(trained, Q)
    again = propose_next(trained, Q)
    assert again.reused and again.design_id == first.design_id
    replaced = propose_next(trained, ProposalOptions("q", "pso", "random", fixed=HELD, replace=True))
    assert replaced.design_id != first.design_id and replaced.row.origin == "exploit"
    assert trained.store.design(first.design_id).status == "abandoned"


def test_an_unfinished_design_blocks_a_new_proposal_unless_replaced(trained):
    trained = configure(trained, schedule__episodes_per_design=5)
    first = propose_next(trained, ProposalOptions("q", "pso", "random", fixed=HELD, replace=True))
    store_synthetic_episodes(trained, first.design_id, np.zeros(9), np.random.default_rng(0), n=2)
    with pytest.raises(ProposalRefused, match="has 2 of its 5 training episodes"):
        propose_next(trained, Q)
    assert (
        propose_next(trained, ProposalOptions("q", "pso", "random", fixed=HELD, replace=True)).row.origin
        == "explore"
    )
    assert trained.store.design(first.design_id).status == "retired"


def test_exploitation_is_refused_while_the_critic_has_seen_too_little(project):
    project = learning_project(project)
    synthetic_history(project, n_manual=0)
    project = configure(project, proposal__min_episodes_to_exploit=50)
    with pytest.raises(ProposalRefused, match="min_episodes_to_exploit"):
        propose_next(project, Q)
    assert len(project.store.designs()) == 5  # nothing recorded
    assert propose_next(project, ProposalOptions("q", "pso", "random", force=True)).row.origin == "exploit"


def test_the_random_strategy_never_optimises(trained):
    proposal = propose_next(trained, ProposalOptions("random", "pso", "random"))
    assert proposal.row.origin == "baseline" and proposal.row.proposer["strategy"] == "random"


def test_the_cli_prints_the_proposal_and_rejects_a_bad_fix(project):
    result = run_cli("next-design", "--json", "-p", str(project.root))
    assert result.returncode == 0, result.stderr
    assert '"origin": "initial"' in result.stdout
    assert_user_error(
        run_cli("next-design", "--replace", "--fix", "front_upper=9", "-p", str(project.root)),
        "front_upper",
        "0.5",
    )
    assert_user_error(run_cli("next-design", "--replace", "--fix", "nose=1", "-p", str(project.root)), "nose")
    assert len(project.store.designs()) == 1  # nothing written by the rejected commands


def test_the_sim_baseline_scores_candidates_by_rollouts_in_the_simulation(trained):
    project = configure(trained, proposal__sim_particles=3, proposal__sim_iterations=1, sim__episode_steps=15)
    proposal = propose_next(project, ProposalOptions("sim", "pso", "random", fixed=HELD))
    details = proposal.row.proposer
    assert proposal.row.origin == "exploit" and details["strategy"] == "sim"
    assert details["adapter"] == "pybullet-sim" and len(details["history"]) == 1
    assert np.isfinite(proposal.row.predicted_objective)


def test_with_the_support_check_the_exploit_and_its_alternatives_all_carry_themselves(trained):
    project = configure(trained, proposal__support_check=True)
    proposal = propose_next(project, Q).as_dict(project)
    assert proposal["origin"] == "exploit"
    space = project.design_space
    for params, reported in [(proposal["params"], proposal["support"])] + [
        (a["params"], a["support"]) for a in proposal["alternatives"]
    ]:
        check = check_support(space.from_mapping(params), "daisy", project.config.proposal.min_clearance)
        assert check.stands and reported["stands"]
        assert reported["torque_margin"] == pytest.approx(check.torque_margin)
    # the unconstrained optimum (the synthetic TARGET) cannot: the check moved the proposal
    assert not check_support(space.from_mapping({**HELD, **target_params(space)}), "daisy", 0.05).stands


def target_params(space):
    unit = space.to_unit(space.original().vector)
    for name, value in zip(FREE, TARGET):
        unit[space.names.index(name)] = value
    return dict(zip(space.names, map(float, space.from_unit(unit))))


def test_a_proposal_that_no_body_could_carry_is_refused_and_nothing_is_recorded(trained):
    project = configure(trained, proposal__support_check=True)
    long_legs = {n: 0.5 for n in project.design_space.names if n.endswith(("upper", "lower"))}
    n_designs = len(project.store.designs())
    with pytest.raises(ProposalRefused, match="stand"):
        propose_next(project, ProposalOptions("q", "pso", "random", fixed=long_legs))
    assert len(project.store.designs()) == n_designs
