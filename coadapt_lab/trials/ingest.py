"""Everything that enters the replay buffers comes through here: trials run on an adapter, and
episode files recorded on a robot. Each episode is stored in one transaction (with the design
becoming active), then trained on; a kill at any point loses at most the episode in flight.
"""

from __future__ import annotations

import json
import math
import sqlite3
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from coadapt_lab.adapters.rollout import run_episode
from coadapt_lab.episodes.episode import Episode
from coadapt_lab.episodes.episode_file import read_episode_file, write_episode_file
from coadapt_lab.errors import AdapterError, InvalidDesign, InvalidEpisode, LabError, write_failure
from coadapt_lab.fabrication.as_built import beyond_tolerance, check_as_built
from coadapt_lab.project.directory import Project
from coadapt_lab.project.store import DesignRow, design_label, episode_label
from coadapt_lab.robots.model import RobotModel

if TYPE_CHECKING:  # torch loads only once there is something to train: a rejected file never waits
    from coadapt_lab.learn.learner import Learner

EpisodeHook = Callable[[int, int, Episode], None]  # (episode id, design id, episode), once stored


def store_episode(
    project: Project, design_id: int, episode: Episode, as_built: dict[str, float] | None = None
) -> int:
    """One transaction: the episode, the design made active, its as-built vector, an event."""
    store = project.store
    clearance = None
    if episode.base_poses is not None:  # a chassis that touches the ground is a fall
        model = RobotModel(project.built_design(store.design(design_id)), project.config.project.robot)
        clearance = model.root_clearance(episode.base_poses)
    with store.atomic():
        episode_id = store.add_episode(design_id, episode, project.config.task, clearance)
        if store.design(design_id).status == "proposed":
            store.set_design_status(design_id, "active")
        if as_built is not None:
            store.set_as_built(design_id, as_built)
        store.log_event(
            "ingest-episodes",
            f"episode-{episode_id:04d} stored for {design_label(design_id)} ({episode.source}, {episode.purpose})",
            {"steps": episode.n_steps, "return": episode.episode_return},
        )
    return episode_id


# from files ---------------------------------------------------------------------------------
@dataclass
class ImportReport:
    imported: list[tuple[str, int]] = field(default_factory=list)  # (file, episode id)
    skipped: list[tuple[str, str]] = field(default_factory=list)  # (file, why)
    rejected: list[tuple[str, str]] = field(default_factory=list)  # (file, error)
    trained_rounds: int = 0
    stopped: str | None = None  # the write the machine refused (a full disk), after which it stopped

    def as_dict(self) -> dict[str, Any]:
        return {
            "imported": [{"file": f, "episode_id": e} for f, e in self.imported],
            "skipped": [{"file": f, "reason": r} for f, r in self.skipped],
            "rejected": [{"file": f, "error": m} for f, m in self.rejected],
            "trained_rounds": self.trained_rounds,
            "stopped": self.stopped,
        }


def episode_files(paths: Iterable[Path]) -> list[Path]:
    """Files as given; folders contribute their *.npz files, sorted."""
    found: list[Path] = []
    for path in paths:
        if path.is_dir():
            found.extend(sorted(path.glob("*.npz")))
        else:
            found.append(path)
    return found


def import_files(
    project: Project,
    paths: Iterable[Path],
    train: bool,
    on_stored: EpisodeHook | None = None,
    progress: Callable[[int, int], None] | None = None,
    rate: str = "check",
    force: bool = False,
    training: Callable[[int, int], None] | None = None,
) -> ImportReport:
    """Validate, store and (unless `train` is False) train on each file, all or nothing per file.
    `rate`: a file at another control rate is refused ("check"), resampled or taken ("force");
    `force` also takes a design vector beyond the as-built tolerance of its design. `training`
    hears (updates done, updates of this round) while each file is trained on."""
    layout, task = project.episode_layout(), project.config.task
    report = ImportReport()
    learner: Learner | None = None
    files = episode_files(paths)
    for done, path in enumerate(files, start=1):
        try:
            parsed = read_episode_file(path, layout, task, "force" if force and rate == "check" else rate)
            design_id, as_built = _resolve_design(project, parsed.design_id, parsed.design, str(path), force)
        except LabError as exc:
            report.rejected.append((str(path), str(exc)))
            continue
        stored = project.store.episode_with_hash(parsed.episode.sha256())
        if stored is not None:
            episode_id, quarantined = stored
            why = "quarantined" if quarantined else "imported"
            report.skipped.append((str(path), f"already {why} as {episode_label(episode_id)} (same content)"))
            continue
        try:
            episode_id = store_episode(project, design_id, parsed.episode, as_built)
        except (OSError, sqlite3.DatabaseError) as exc:  # rolled back: the file is not stored
            report.stopped = _stopped(exc, project, f"{path} was not stored")
            break
        report.imported.append((str(path), episode_id))
        if on_stored:
            on_stored(episode_id, design_id, parsed.episode)
        if train and parsed.episode.purpose == "train":  # an evaluation stays out of the buffers
            try:
                if learner is None:
                    from coadapt_lab.learn.learner import Learner

                    learner = Learner.open(project)  # reads this episode from the store with the rest
                else:
                    learner.add_stored_episode(episode_id, design_id, parsed.episode)
                report.trained_rounds += learner.catch_up(updates=training)
            except (OSError, sqlite3.DatabaseError) as exc:  # the last checkpoint stands
                report.stopped = _stopped(
                    exc, project, f"{path} is stored; its training is redone at the next run"
                )
                break
        if progress:
            progress(done, len(files))
    return report


def _stopped(exc: BaseException, project: Project, kept: str) -> str:
    """Why an import stopped at a write the machine refused, and what of the file was kept."""
    message = write_failure(exc, project.root)
    if message is None:
        raise exc
    return f"{message}: {kept}; the files after it were not read"


def _resolve_design(
    project: Project, design_id: int | None, vector: dict[str, float] | None, where: str, force: bool = False
) -> tuple[int, dict[str, float] | None]:
    """The design an episode file belongs to, and its measured vector if it brings the first one.
    A vector must lie within the as-built tolerance of the design's as-built vector (of its
    proposal, before one is recorded), unless `force`."""
    store = project.store
    if design_id is None:
        if vector is not None:
            return _design_matching(project, vector, where), None
        current = store.current_design()
        if current is None:
            raise InvalidEpisode(f"{where}: metadata names no design and the project has no current design")
        return current.id, None
    try:
        row = store.design(design_id)
    except LabError:
        raise InvalidEpisode(
            f"{where}: metadata.design_id = {design_id}: {design_label(design_id)} does not exist"
        ) from None
    if row.status in ("abandoned", "infeasible"):
        raise InvalidEpisode(f"{where}: {row.label} is {row.status}: expected a design that was built")
    if vector is None:
        return row.id, None
    try:
        measured = check_as_built(project, row, vector, force=True)  # validated only
    except InvalidDesign as exc:
        raise InvalidEpisode(f"{where}: metadata.design does not match {row.label}: {exc}") from None
    off = beyond_tolerance(project, row.effective_params, measured)
    if off and not force:
        which = "recorded as-built vector" if row.as_built is not None else "proposal"
        raise InvalidEpisode(
            f"{where}: metadata.design does not match {row.label}'s {which}: {off}; record a new "
            "design if the prototype was rebuilt, or use --force"
        )
    if row.as_built is None and any(
        not math.isclose(measured[k], row.params[k], abs_tol=1e-9) for k in measured
    ):
        return row.id, measured  # the first measurement of this prototype becomes its as-built vector
    return row.id, None


def _design_matching(project: Project, vector: dict[str, float], where: str) -> int:
    space = project.design_space
    try:
        wanted = space.from_mapping(vector).as_dict()
    except InvalidDesign as exc:
        raise InvalidEpisode(f"{where}: metadata.design: {exc}") from None
    for row in project.store.designs():
        if beyond_tolerance(project, row.effective_params, wanted) is None:
            return row.id  # within the as-built tolerance of what was built
    raise InvalidEpisode(
        f"{where}: metadata.design matches no design of the project: record it with "
        f"`coadapt-lab design add --json FILE` first ({json.dumps(vector)[:60]}...)"
    )


# from an adapter ----------------------------------------------------------------------------
@dataclass
class TrialReport:
    episodes: list[dict[str, Any]] = field(default_factory=list)  # id, purpose, steps, return, policy
    interrupted: str | None = None  # after Ctrl-C: exactly what was kept of the trial in flight
    repeats: list[str] = field(default_factory=list)  # trials identical to a stored one, not stored
    waited_s: float = 0.0  # how long the robot waited for training in the background


def run_trials(
    project: Project,
    adapter: Any,
    adapter_name: str,
    n_episodes: int,
    train: bool = True,
    on_stored: EpisodeHook | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    overlap: bool = False,
    say: Callable[[str], None] | None = None,
) -> TrialReport:
    """N training episodes on the current design with the current policy (the population policy
    for a design's first episodes), training after each, and a deterministic evaluation every
    `schedule.eval_every` episodes. With `overlap` each round trains in a worker process while
    the next trial runs (learn/background.py); the robot waits, and `say`s so, only when training
    is more than one episode behind, or before an evaluation (it measures the newest policy).
    Without it the order is the paper's and bit-for-bit reproducible. Each episode's metadata
    says which episode the acting networks were trained through (`trained_through`). Ctrl-C
    keeps a training episode in flight (truncated), drops an evaluation in flight, and stops;
    `interrupted` says which."""
    from coadapt_lab.learn.background import BackgroundTrainer

    row, learner = _mounted(project, adapter)
    learner.catch_up()
    trainer = BackgroundTrainer(project.root, learner) if train and overlap else None
    run = _TrialRun(project, adapter, adapter_name, row, learner, trainer, on_stored, progress, say)
    try:
        run.trials(n_episodes, train)
    finally:
        if trainer is not None:
            trainer.close(finish=run.report.interrupted is None)
            run.report.waited_s = trainer.waited_s
    return run.report


@dataclass
class _TrialRun:
    """One `run_trials` call: what its trials share, and the report they fill."""

    project: Project
    adapter: Any
    adapter_name: str
    row: DesignRow
    learner: Learner
    trainer: Any  # a BackgroundTrainer, or None to train between the trials
    on_stored: EpisodeHook | None
    progress: Callable[[dict[str, Any]], None] | None
    say: Callable[[str], None] | None
    report: TrialReport = field(default_factory=TrialReport)

    def trials(self, n_episodes: int, train: bool) -> None:
        """The evaluation a stop left owed first, then the trials; stops early, the report
        saying why, at a Ctrl-C or a safety stop."""
        from coadapt_lab.propose.schedule import evaluations_owed

        schedule = self.project.config.schedule
        if evaluations_owed(self.project, self.row.id):
            if not self._evaluation(
                _trial_seed(self.project, self.row.id, self.project.store.next_episode_id())
            ):
                return
        for _ in range(n_episodes):
            if not self._wait_for_training(1, "it was more than one episode behind"):
                return
            seed = self._training_trial(train)
            if seed is None:
                return
            n_trained_here = self.project.store.counts()[self.row.id][0]
            if schedule.eval_every and n_trained_here % schedule.eval_every == 0:
                if not self._wait_for_training(0, "an evaluation measures the newest policy"):
                    return
                if not self._evaluation(seed + 1):
                    return

    def _wait_for_training(self, at_most_pending: int, why: str) -> bool:
        """Until the background trainer (if any) has at most so many rounds left; False after a
        Ctrl-C while waiting (the report says so)."""
        if self.trainer is None:
            return True
        try:
            waited = self.trainer.wait(at_most_pending)
        except KeyboardInterrupt:
            self.report.interrupted = (
                "every trial is stored; the training rounds not finished are redone on the next run"
            )
            return False
        if waited > 0.05 and self.say:
            self.say(f"the robot waited {waited:.1f} s for training ({why})")
        return True

    def _training_trial(self, train: bool) -> int | None:
        """One exploring trial, stored and trained on (here, or handed to the trainer): its seed,
        or None when the run stops here."""
        project, learner, row, report = self.project, self.learner, self.row, self.report
        population = learner.acts_with_population(row.id)
        seed = _trial_seed(project, row.id, project.store.next_episode_id())
        noise = learner.agent.trial_noise(seed)
        scaled = learner.scaled_design(row.id)

        def policy(obs: np.ndarray) -> np.ndarray:
            return learner.agent.act(obs, scaled, population, deterministic=False, noise=noise)

        acted = "population" if population else "individual", learner.last_trained_episode or None
        episode, interrupted = run_episode(
            self.adapter, policy, seed, project.config.task, source=self.adapter_name
        )
        entry = _store_trial(project, row.id, episode, *acted, self.on_stored, report)
        if entry:
            report.episodes.append(entry)
            learner.add_stored_episode(entry["id"], row.id, episode)
            if self.progress:  # reported once stored, before the round: a stop in training keeps it
                self.progress(entry)
        if interrupted:
            reason = episode.metadata.get("stop_reason") if episode else None
            stopped = f"safety stop ({reason}): " if reason and reason != "Ctrl-C" else ""
            report.interrupted = stopped + (
                f"the training episode in flight is stored as {episode_label(entry['id'])} (truncated at "
                f"{entry['steps']} steps)"
                if entry
                else "the training episode in flight had taken no step: nothing was stored"
            )
            return None
        if train and entry and self.trainer is not None:
            self.trainer.submit(entry["id"])
        elif train and entry:
            try:
                learner.train_round(entry["id"])
            except KeyboardInterrupt:  # the last checkpoint stands; the round is redone next time
                report.interrupted = (
                    f"{episode_label(entry['id'])} is stored; its training round was cut short and is "
                    "redone on the next run"
                )
                return None
        return seed

    def _evaluation(self, seed: int) -> bool:
        """A deterministic trial of the individual policy, stored; False if it was cut short."""
        learner, row = self.learner, self.row
        scaled = learner.scaled_design(row.id)
        evaluation, interrupted = run_episode(
            self.adapter,
            lambda obs: learner.agent.act(obs, scaled, population=False, deterministic=True),
            seed,
            self.project.config.task,
            purpose="eval",
            source=self.adapter_name,
        )
        if interrupted:  # an evaluation cut short would rank the design unfairly
            self.report.interrupted = (
                "the evaluation in flight was dropped (an evaluation cut short is not stored)"
            )
            return False
        acted = "individual-deterministic", learner.last_trained_episode or None
        entry = _store_trial(self.project, row.id, evaluation, *acted, self.on_stored, self.report)
        if entry:
            self.report.episodes.append(entry)
            if self.progress:
                self.progress(entry)
        return True


def _mounted(project: Project, adapter: Any) -> tuple[DesignRow, Learner]:
    """The current design, mounted on the adapter once its spec is checked, and the learner."""
    row = project.store.current_design()
    if row is None:
        raise LabError(
            "the project has no current design: run `coadapt-lab next-design` or `design add` first"
        )
    layout = project.episode_layout()
    if (adapter.spec.n_obs, adapter.spec.n_act) != (layout.n_obs, layout.n_act):
        raise AdapterError(
            f"adapter spec has {adapter.spec.n_obs} observations and {adapter.spec.n_act} actions: "
            f"expected {layout.n_obs} and {layout.n_act} for robot {layout.robot}"
        )
    # a simulation builds the design; a robot's adapter learns its limits and stand pose from it
    adapter.mount(project.built_design(row))
    from coadapt_lab.learn.learner import Learner

    return row, Learner.open(project)


def _trial_seed(project: Project, design_id: int, episode_id: int) -> int:
    """The seed of the trial to be stored as `episode_id`: ids are never reused (not after a
    quarantine or removal), so neither are seeds; a trial lost to a kill is rerun with its own."""
    return int(np.random.default_rng([project.seed, design_id, episode_id]).integers(2**31))


def dry_run_trials(
    project: Project,
    adapter: Any,
    adapter_name: str,
    n_episodes: int,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """N trials as `run_trials` would run them next (the current design, the policy its next
    episode would use), stored nowhere and trained on by nothing: each episode is written to a
    scratch file and read back by the import rules, so a dry run also proves the files valid."""
    row, learner = _mounted(project, adapter)
    scaled = learner.scaled_design(row.id)
    population = learner.acts_with_population(row.id)
    layout, task = project.episode_layout(), project.config.task
    next_id = project.store.next_episode_id()
    results: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="coadapt-dry-run-") as scratch:
        for trial in range(1, n_episodes + 1):
            seed = _trial_seed(project, row.id, next_id + trial - 1)
            noise = learner.agent.trial_noise(seed)
            episode, interrupted = run_episode(
                adapter,
                lambda obs, noise=noise: learner.agent.act(obs, scaled, population, False, noise),
                seed,
                task,
                source=adapter_name,
            )
            result: dict[str, Any] = {
                "trial": trial,
                "policy": "population" if population else "individual",
                "steps": 0,
                "stop_reason": "Ctrl-C" if interrupted and episode is None else None,
            }
            if episode is not None:
                path = Path(scratch) / f"trial-{trial}.npz"
                metadata = {**episode.metadata, "robot": layout.robot, "design_id": row.id}
                write_episode_file(path, episode, metadata, adapter.spec.control_hz, with_rewards=False)
                read_episode_file(path, layout, task)  # raises InvalidEpisode: the rules of an import
                result.update(
                    steps=episode.n_steps,
                    episode_return=episode.episode_return,
                    forward_m=task.summary(episode.base_poses).forward_m,
                    stop_reason=episode.metadata.get("stop_reason"),
                )
            results.append(result)
            if progress:
                progress(result)
            if interrupted:
                break
    return results


def _store_trial(
    project: Project,
    design_id: int,
    episode: Episode | None,
    policy: str,
    trained_through: int | None,
    on_stored: EpisodeHook | None,
    report: TrialReport,
) -> dict[str, Any] | None:
    if episode is None:
        return None
    same = project.store.episode_with_hash(episode.sha256())
    if same is not None:  # a stand-in that ignores the seed, run twice with the same networks
        report.repeats.append(
            f"the {episode.purpose} trial repeated {episode_label(same[0])} exactly (a deterministic "
            "stand-in for the robot): stored once"
        )
        return None
    # which networks acted: the policy, and the last episode they were trained on
    acted = {"policy": policy, "trained_through": trained_through}
    episode = Episode(**{**episode.__dict__, "metadata": {**episode.metadata, **acted}})
    episode_id = store_episode(project, design_id, episode)
    if on_stored:
        on_stored(episode_id, design_id, episode)
    return {
        "id": episode_id,
        "purpose": episode.purpose,
        "steps": episode.n_steps,
        "return": episode.episode_return,
        "policy": policy,
        "truncated": episode.truncated,
    }


def write_template(project: Project, path: Path, n_steps: int = 20) -> None:
    """An example episode file: a short scripted tripod walk of the simulated robot on the
    current (else the original) design, with base poses and no rewards (they are computed)."""
    from datetime import UTC, datetime

    from coadapt_lab.adapters.registry import adapter_name_for, open_adapter
    from coadapt_lab.episodes.episode_file import write_episode_file
    from coadapt_lab.robots.gaits import Gait

    row = project.store.current_design()
    space = project.design_space
    design = project.built_design(row) if row else space.original()
    robot = project.config.project.robot
    simulation = adapter_name_for(None, robot)
    adapter = open_adapter(simulation, robot, replace(project.config.sim, episode_steps=n_steps))
    clock, gait = iter(range(n_steps)), Gait.of(robot)
    try:
        adapter.mount(design)
        episode, _ = run_episode(
            adapter,
            lambda obs: gait.action(next(clock), adapter.spec.control_hz),
            seed=0,
            task=project.config.task,
        )
    finally:
        adapter.close()
    assert episode is not None
    metadata = {
        "robot": project.config.project.robot,
        "design_id": row.id if row else None,
        "design": design.as_dict(),
        "recorded_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "adapter": f"{simulation} (template)",
    }
    write_episode_file(path, episode, metadata, adapter.spec.control_hz, with_rewards=False)
