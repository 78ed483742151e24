"""Every stage's output paths, in one place: ``dvc.yaml``, the stages, the report, the API and
``play`` agree on them (and read a replicate's trajectory files through them).

Model files go under ``data/`` (DVC-cached); small metrics under ``reports/metrics/``
(committed). Every seed of ``seeds`` is a replicate of the whole pipeline: its own expert
(``data/expert/seed_<s>``), its own dataset (``data/dataset/seed_<s>``) and control prompts
(``data/control_prompts/seed_<s>``), and every model of that seed reads that seed's data. The
seeds of ``claims.seeds`` are replicates too, in the cells the report's claims are decided in
(every cell of Tables 1, 3 and 4, whose stages train both lists side by side, and Prompt-DTLA's
claim cells, the stages ``<stage>_claims``: :class:`SeedLists`), and their files take the same
layout under ``data/claims/``, ``reports/metrics/claims/`` and ``reports/claims/`` (:class:`Replicates`). The
report derives the exact files of the current grid from ``params.yaml``
(:func:`policy_metrics_files`, :func:`table1_metrics_files`: both seed lists), never from what a
folder happens to hold. No stage writes
wall-clock: a rerun leaves the committed files byte-identical (``scripts/benchmark.py``
measures time). How a trained model is loaded from these paths: :mod:`dtla.training.loading`.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from dtla.config import READING_VARIANTS, Params, ParamsError, Paths
from dtla.data.trajectories import TrajectoryStore

# --- Which seed list: the whole grid's, or the claims' -----------------------------------------
@dataclass(frozen=True)
class Replicates:
    """A seed list and where its seeds' files go: ``seeds`` (``name`` "", under ``data/``,
    ``reports/metrics/`` and ``reports/``) or ``claims.seeds`` (``name`` "claims", the same layout
    under ``data/claims/``, ``reports/metrics/claims/`` and ``reports/claims/``). A stage trains one
    list or both (:class:`SeedLists`); a seed's files go under its own list's root whichever stage
    trains it, so a stage that trains ``seeds`` alone depends on no file of ``claims.seeds``. A
    replicate's seed derivation (:func:`dtla.config.replicate_seed`) is the same in both: a seed's
    models do not depend on its list."""

    name: str = ""

    def __post_init__(self) -> None:
        if self.name not in ("", "claims"):
            raise ValueError(f"unknown seed list {self.name!r}; allowed: '' (seeds), 'claims' (claims.seeds)")

    def seeds(self, params: Params) -> list[int]:
        return params.claims.seeds if self.name else params.seeds

    def data(self) -> Path:
        return Paths.data / self.name if self.name else Paths.data

    def metrics(self) -> Path:
        return Paths.metrics / self.name if self.name else Paths.metrics

    def reports(self) -> Path:
        """The root of DVCLive's curves (``reports/expert``, ``reports/claims/expert``)."""
        return Paths.reports / self.name if self.name else Paths.reports


BASE = Replicates()
CLAIMS = Replicates("claims")
REPLICATES = (BASE, CLAIMS)


@dataclass(frozen=True)
class SeedLists:
    """The seed lists one stage trains, every seed of them side by side in one pool of workers:
    ``seeds`` alone (``--replicates seeds``: the cells outside the claims), ``claims.seeds`` alone
    (``--replicates claims``: the stages ``<stage>_claims``, the claims' Prompt-DTLA cells beside
    their ``seeds`` stage), or both (``--replicates all``: the ten replicates of every cell a Table
    1, 3 or 4 claim reads, and the expert, data and LAMs under them). A stage lists in dvc.yaml the
    params of the lists it trains, and writes each list's files under that list's root."""

    lists: tuple[Replicates, ...]

    def seeds(self, params: Params) -> list[int]:
        """Every seed the stage trains: its lists' seeds, in order."""
        return [seed for each in self.lists for seed in each.seeds(params)]

    def layouts(self, params: Params) -> dict[int, Replicates]:
        """Seed -> the list whose root holds its files, for every seed the stage trains (``params``:
        the stage's, :func:`replicate_params`, whose ``seeds`` are those seeds)."""
        if len(self.lists) == 1:
            return {seed: self.lists[0] for seed in params.seeds}
        claims = set(params.claims.seeds)
        return {seed: CLAIMS if seed in claims else BASE for seed in params.seeds}

    def stage_suffix(self) -> str:
        """``"_claims"`` for the claims' own stages, else ``""``: a stage's name is ``<stage><suffix>``."""
        return "_claims" if self.lists == (CLAIMS,) else ""

    @property
    def claims_only(self) -> bool:
        return self.lists == (CLAIMS,)


SEEDS = SeedLists((BASE,))
CLAIMS_ONLY = SeedLists((CLAIMS,))
ALL = SeedLists((BASE, CLAIMS))
_SEED_LISTS = {"seeds": SEEDS, "claims": CLAIMS_ONLY, "all": ALL}


def add_replicates_argument(parser: argparse.ArgumentParser) -> None:
    """``--replicates seeds|claims|all``: the seed lists the stage trains (:class:`SeedLists`)."""
    parser.add_argument("--replicates", choices=tuple(_SEED_LISTS), default="seeds",
                        help="the seed lists to train: seeds (the default), claims (claims.seeds: the claims' "
                             "Prompt-DTLA cells, files under data/claims/ and reports/metrics/claims/) or all "
                             "(both, side by side: the ten replicates of a Table 1, 3 or 4 cell)")


def replicates_from(args: argparse.Namespace) -> SeedLists:
    return _SEED_LISTS[getattr(args, "replicates", "seeds")]


def replicate_params(params: Params, lists: SeedLists) -> Params:
    """``params`` whose ``seeds`` is every seed the stage trains (:meth:`SeedLists.seeds`), so that
    every ``params.seeds`` of its code means its own seeds; ``claims.seeds`` keeps its value."""
    if lists == SEEDS:
        return params
    return params.model_copy(update={"seeds": lists.seeds(params)})


def by_list(lists: SeedLists, layouts: dict[int, Replicates], items: list, seed_of: Callable[[object], int]
            ) -> list[tuple[Replicates, list]]:
    """``items`` (each of one seed: ``seed_of(item)``) grouped by the list that holds its seed, in
    ``lists``' order: each group is written under its list's root."""
    return [(each, [item for item in items if layouts[seed_of(item)] == each]) for each in lists.lists]


def grid_for(lists: SeedLists, grid: Callable[[], list[int]], claims: Callable[[], list[int]]) -> list[int]:
    """The values a stage's command-line grid value may take: ``grid()`` (its list in params.yaml),
    or ``claims()`` (the claims' cells) for the stages ``<stage>_claims``; the other list is never
    read, so that a stage tracks only its own."""
    return claims() if lists.claims_only else grid()


# --- The expert and its data: one replicate per seed -----------------------------------------
EXPERT_MODELS = Paths.data / "expert"
EXPERT_LIVE = Paths.reports / "expert"
EXPERT_METRICS = Paths.metrics / "expert.json"
DATASETS = Paths.data / "dataset"
DATASET_METRICS = Paths.metrics / "dataset.json"


def expert_models_dir(replicates: Replicates = BASE) -> Path:
    """Stage ``expert``'s output folder of a seed list (``data/expert``; ``claims.seeds``: ``data/claims/expert``)."""
    return replicates.data() / "expert"


def expert_metrics(replicates: Replicates = BASE) -> Path:
    return replicates.metrics() / EXPERT_METRICS.name


def expert_model(seed: int, replicates: Replicates = BASE) -> Path:
    """Stage ``expert``'s PPO oracle of replicate ``seed``."""
    return expert_models_dir(replicates) / f"seed_{seed}" / "model.pt"


def expert_live_dir(seed: int, replicates: Replicates = BASE) -> Path:
    """DVCLive's folder of one expert's PPO curves (``reports/expert/seed_<s>``)."""
    return replicates.reports() / EXPERT_LIVE.name / f"seed_{seed}"


def datasets_dir(replicates: Replicates = BASE) -> Path:
    """Stage ``dataset``'s output folder of a seed list (``data/dataset``; ``claims.seeds``: ``data/claims/dataset``)."""
    return replicates.data() / DATASETS.name


def dataset_metrics(replicates: Replicates = BASE) -> Path:
    return replicates.metrics() / DATASET_METRICS.name


def dataset_dir(seed: int, replicates: Replicates = BASE) -> Path:
    """Stage ``dataset``'s files of replicate ``seed``, rolled out by ``expert_model(seed)``."""
    return datasets_dir(replicates) / f"seed_{seed}"


def train_trajectories(seed: int, replicates: Replicates = BASE) -> Path:
    """The 10k training trajectories of replicate ``seed``: every model of that seed trains on them."""
    return dataset_dir(seed, replicates) / "train.npz"


def prompt_trajectories(env_name: str, seed: int, replicates: Replicates = BASE) -> Path:
    """Replicate ``seed``'s expert demonstrations of every held-out task of ``env_name``: its
    prompts and its held-out labelled transitions."""
    return dataset_dir(seed, replicates) / f"prompts_{env_name}.npz"


def train_store(seed: int, replicates: Replicates = BASE) -> TrajectoryStore:
    """Replicate ``seed``'s training trajectories, read."""
    return TrajectoryStore.load(train_trajectories(seed, replicates))


def prompt_store(env_name: str, seed: int, replicates: Replicates = BASE) -> TrajectoryStore:
    """Replicate ``seed``'s demonstrations of ``env_name``'s held-out tasks, read."""
    return TrajectoryStore.load(prompt_trajectories(env_name, seed, replicates))


def control_store(env_name: str, seed: int, replicates: Replicates = BASE) -> TrajectoryStore:
    """Replicate ``seed``'s same-room wrong-target demonstrations (stage ``control_prompts``), read."""
    return TrajectoryStore.load(control_prompts(env_name, seed, replicates))


# --- Variants: the default pipeline, and the one without the egocentric prior ----------------
@dataclass(frozen=True)
class Variant:
    """Which pipeline a model belongs to: the default one (the LAM and the VPT IDM with the
    egocentric prior) or the one without the prior (``no_prior`` in params.yaml): the vanilla LAM
    with ``num_codes`` codes and what is built on it, or the plain VPT IDM (``num_codes`` None)
    and what is built on it. ``name`` is results.csv's ``variant`` column ("" for the default)."""

    prior: bool = True
    num_codes: int | None = None

    def __post_init__(self) -> None:
        if self.prior and self.num_codes is not None:
            raise ValueError("the default variant takes its K from lam.num_codes; num_codes is for no_prior only")

    @property
    def name(self) -> str:
        if self.prior:
            return ""
        return "no_prior" if self.num_codes is None else f"no_prior_k{self.num_codes}"

    def suffix(self) -> str:
        """``""`` or ``"_no_prior_k60"``: appended to a stage's file names."""
        return f"_{self.name}" if self.name else ""

    def folder(self, kind: str, root: Path = Paths.data) -> Path:
        """``data/<kind>`` (default), ``data/<kind>_no_prior/k<K>`` or ``data/<kind>_no_prior`` (under
        ``root``: ``data/claims`` for the claims' seeds)."""
        if self.prior:
            return root / kind
        base = root / f"{kind}_no_prior"
        return base if self.num_codes is None else base / f"k{self.num_codes}"


DEFAULT = Variant()


def no_prior(num_codes: int | None = None) -> Variant:
    return Variant(prior=False, num_codes=num_codes)


# --- Table 1: the LAM, the action decoder and the VPT IDM -----------------------------------
TABLE1_METRICS = Paths.metrics / "table1"


def _lam_variant(variant: Variant) -> Variant:
    if not variant.prior and variant.num_codes is None:
        raise ValueError("a LAM without the prior needs its num_codes (no_prior.lam_num_codes)")
    return variant


def lam_models_dir(variant: Variant = DEFAULT, replicates: Replicates = BASE) -> Path:
    """Stage ``lam``'s output folder (``data/lam``), or ``lam_no_prior@<K>``'s (``data/lam_no_prior/k<K>``);
    under ``data/claims`` for the seeds of ``claims.seeds``."""
    return _lam_variant(variant).folder("lam", replicates.data())


def lam_model(seed: int, variant: Variant = DEFAULT, replicates: Replicates = BASE) -> Path:
    return lam_models_dir(variant, replicates) / f"seed_{seed}" / "model.pt"


def lam_live_dir(seed: int, variant: Variant = DEFAULT, replicates: Replicates = BASE) -> Path:
    """DVCLive's folder of the LAM's training curves (``reports/[claims/]lam[_no_prior/k<K>]/seed_<s>``)."""
    return replicates.reports() / lam_models_dir(variant, replicates).relative_to(replicates.data()) / f"seed_{seed}"


def lam_metrics_dir(variant: Variant = DEFAULT, replicates: Replicates = BASE) -> Path:
    """``reports/metrics/[claims/]lam`` or ``reports/metrics/[claims/]lam_no_prior/k<K>``."""
    return replicates.metrics() / lam_models_dir(variant, replicates).relative_to(replicates.data())


def lam_metrics(seed: int, variant: Variant = DEFAULT, replicates: Replicates = BASE) -> Path:
    return lam_metrics_dir(variant, replicates) / f"seed_{seed}.json"


def lam_variants(params: Params) -> list[Variant]:
    """The LAMs every seed of both lists trains (Table 1 reads each): with the prior, then the
    vanilla LAM at each K of ``no_prior.lam_num_codes``."""
    return [DEFAULT] + [no_prior(k) for k in params.no_prior.lam_num_codes]


def action_model_dir(kind: str, n_labelled: int, variant: Variant = DEFAULT, replicates: Replicates = BASE) -> Path:
    """The output folder of stage ``<kind>@<n>`` (``kind``: ``decoder`` or ``idm``): every seed's
    model; ``data/decoder_no_prior/k<K>/n<n>``, ``data/idm_no_prior/n<n>`` without the prior; under
    ``data/claims`` for the seeds of ``claims.seeds``."""
    if kind == "decoder":
        _lam_variant(variant)
    elif variant.num_codes is not None:
        raise ValueError("an IDM has no codes: its variant without the prior is no_prior()")
    return variant.folder(kind, replicates.data()) / f"n{n_labelled}"


def action_model(kind: str, seed: int, n_labelled: int, variant: Variant = DEFAULT,
                 replicates: Replicates = BASE) -> Path:
    return action_model_dir(kind, n_labelled, variant, replicates) / f"seed_{seed}.pt"


def table1_metrics_dir(kind: str, n_labelled: int, variant: Variant = DEFAULT, replicates: Replicates = BASE) -> Path:
    """``reports/metrics/[claims/]table1/<kind>[_no_prior[_k<K>]]_n<n>``."""
    action_model_dir(kind, n_labelled, variant)  # checks the pairing of kind and variant
    return replicates.metrics() / TABLE1_METRICS.name / f"{kind}{variant.suffix()}_n{n_labelled}"


def table1_metrics(kind: str, seed: int, n_labelled: int, variant: Variant = DEFAULT,
                   replicates: Replicates = BASE) -> Path:
    return table1_metrics_dir(kind, n_labelled, variant, replicates) / f"seed_{seed}.json"


def table1_models(params: Params) -> list[tuple[str, Variant]]:
    """(kind, variant) of every action model of Table 1, each trained by both seed lists: the default
    decoder and IDM, the decoder of each vanilla LAM (:func:`lam_variants`) and the plain IDM."""
    return ([("decoder", DEFAULT), ("idm", DEFAULT)]
            + [("decoder", variant) for variant in lam_variants(params)[1:]] + [("idm", no_prior())])


def table1_sizes(params: Params) -> list[int]:
    """The labelled sizes n of the decoders and IDMs (both seed lists): ``labelled.n_trajectories``."""
    return params.labelled.n_trajectories


def table1_metrics_files(params: Params) -> list[Path]:
    """Every decoder's and IDM's metrics file of the current DAG, each seed's own: ``seeds``, then
    ``claims.seeds`` (each under its list's root), at every n."""
    return [table1_metrics(kind, seed, n, variant, replicates) for replicates in REPLICATES
            for kind, variant in table1_models(params)
            for seed in replicates.seeds(params) for n in table1_sizes(params)]


def check_in_grid(name: str, value: int, allowed: list[int]) -> None:
    """A command-line grid value must be one that params.yaml lists (dvc.yaml's matrix)."""
    if value not in allowed:
        raise ParamsError(f"--{name} {value} is not in params.yaml's list {allowed}; allowed: one of those")


def add_variant_argument(parser: argparse.ArgumentParser, on: str) -> None:
    """The command-line switch of a stage's no-prior twin: ``--no-prior-codes K`` where the model
    is (built on) a LAM (``on="lam"``), ``--no-prior`` where it is (built on) the VPT IDM."""
    if on == "lam":
        parser.add_argument("--no-prior-codes", type=int, metavar="K",
                            help="the vanilla LAM with K codes (no_prior in params.yaml) instead of the default LAM")
    elif on == "idm":
        parser.add_argument("--no-prior", action="store_true", help="the plain VPT IDM (no_prior in params.yaml)")
    else:
        raise ValueError(f"on = {on!r}; allowed: lam, idm")


def variant_from(args: argparse.Namespace, allowed_codes: Callable[[], list[int]]) -> Variant:
    """The variant the command line names; a K is checked against ``allowed_codes()`` (the list of
    params.yaml that dvc.yaml's matrix takes it from), read only when a K is given."""
    if getattr(args, "no_prior", False):
        return no_prior()
    k = getattr(args, "no_prior_codes", None)
    if k is None:
        return DEFAULT
    check_in_grid("no-prior-codes", k, allowed_codes())
    return no_prior(k)


# --- Tables 3-5: the policies ----------------------------------------------------------------
POLICY_METRICS = Paths.metrics / "policies"
POLICY_MODELS = Paths.data / "policies"
CONTROL_PROMPTS = Paths.data / "control_prompts"

# Policy stage -> (results.csv method, paper table of its rows).
POLICY_STAGES = {
    "bc": ("bc", 5),
    "vpt_bc": ("vpt_bc", 3),
    "la_policy": ("la_policy", 4),
    "prompt_dtla": ("prompt_dtla", 5),
    "prompt_dtla_paper": ("prompt_dtla_paper", 5),
}


def policy_stage_name(stage: str, n_unlabelled: int, n_labelled: int | None = None,
                      variant: Variant = DEFAULT) -> str:
    """``bc_n1000``, ``vpt_bc_l20_n1000``, ``vpt_bc_no_prior_l20_n1000``: one grid point's files."""
    if stage not in POLICY_STAGES:
        raise ValueError(f"unknown policy stage {stage!r}; allowed: {', '.join(POLICY_STAGES)}")
    labelled = f"_l{n_labelled}" if n_labelled is not None else ""
    return f"{stage}{variant.suffix()}{labelled}_n{n_unlabelled}"


def policy_metrics(stage: str, n_unlabelled: int, n_labelled: int | None = None, variant: Variant = DEFAULT,
                   replicates: Replicates = BASE) -> Path:
    return replicates.metrics() / POLICY_METRICS.name / f"{policy_stage_name(stage, n_unlabelled, n_labelled, variant)}.json"


def policy_model(stage: str, n_unlabelled: int, n_labelled: int | None, seed: int, variant: Variant = DEFAULT,
                 replicates: Replicates = BASE) -> Path:
    return (replicates.data() / POLICY_MODELS.name / policy_stage_name(stage, n_unlabelled, n_labelled, variant)
            / f"seed_{seed}.pt")


def la_policy_checkpoints(n_unlabelled: int, seed: int, variant: Variant = DEFAULT,
                          replicates: Replicates = BASE) -> Path:
    """Every evaluation checkpoint of one seed's latent policy (stage ``la_policy@<N>``)."""
    return (replicates.data() / POLICY_MODELS.name / policy_stage_name("la_policy", n_unlabelled, None, variant)
            / f"seed_{seed}_checkpoints.pt")


def control_prompts_dir(replicates: Replicates = BASE) -> Path:
    """Stage ``control_prompts``'s output folder of a seed list (``claims.seeds``: ``data/claims/control_prompts``)."""
    return replicates.data() / CONTROL_PROMPTS.name


def control_prompts(env_name: str, seed: int, replicates: Replicates = BASE) -> Path:
    """Same-room, wrong-target demonstrations by replicate ``seed``'s expert, for the Prompt-DTLA controls."""
    return control_prompts_dir(replicates) / f"seed_{seed}" / f"{env_name}.npz"


def policy_grid(params: Params, replicates: Replicates = BASE) -> list[tuple[str, int, int | None, Variant]]:
    """(stage, N, L, variant) of every policy grid point of the current DAG (``dvc.yaml``'s matrices)
    that a seed list's seeds are trained at: for ``claims.seeds``, :func:`claims_policy_grid`."""
    if replicates.name:
        return claims_policy_grid(params)
    pol, prior = params.policies, params.no_prior
    grid: list[tuple[str, int, int | None, Variant]] = [("bc", n, None, DEFAULT) for n in pol.n_unlabelled]
    for variant in (DEFAULT, no_prior()):
        grid += [("vpt_bc", n, l, variant) for l in pol.n_labelled for n in pol.n_unlabelled]
    for variant in (DEFAULT, *(no_prior(k) for k in prior.policy_num_codes)):
        grid += [("la_policy", n, l, variant) for l in pol.n_labelled for n in pol.n_unlabelled]
    grid += [("prompt_dtla", n, None, DEFAULT) for n in params.prompt_dtla.n_unlabelled]
    grid += [("prompt_dtla_paper", n, None, DEFAULT) for n in params.prompt_dtla.paper_recipe_n_unlabelled]
    for variant in (no_prior(k) for k in prior.policy_num_codes):
        grid += [(stage, n, None, variant) for stage in ("prompt_dtla", "prompt_dtla_paper")
                 for n in prior.prompt_dtla_n_unlabelled]
    return grid


# The policy stages of Tables 3-4 (and BC, Table 5's baseline): every cell trains both seed lists.
TEN_REPLICATE_POLICIES = ("bc", "vpt_bc", "la_policy")


def claims_policy_grid(params: Params) -> list[tuple[str, int, int | None, Variant]]:
    """(stage, N, L, variant) of the policy grid points that ``claims.seeds`` is trained at: every
    cell of BC, VPT-BC and the LA policy, with and without the prior (their stages train both lists),
    then Prompt-DTLA in our recipe at each N of ``claims.n_unlabelled`` (the stages ``prompt_dtla_claims@N``)."""
    return ([key for key in policy_grid(params) if key[0] in TEN_REPLICATE_POLICIES]
            + [("prompt_dtla", n, None, DEFAULT) for n in params.claims.n_unlabelled])


def policy_metrics_files(params: Params) -> list[Path]:
    """The metrics file of every policy grid point of each seed list: the grid over ``seeds``, then
    the claims' cells over ``claims.seeds`` (one file per grid point and list, each seed's rows inside)."""
    return [policy_metrics(stage, n, l, variant, replicates) for replicates in REPLICATES
            for stage, n, l, variant in policy_grid(params, replicates)]


# --- Minari export: the dataset for offline-RL code outside this repository -------------------
MINARI_DIR = Paths.data / "minari"  # MINARI_DATASETS_PATH for minari.load_dataset


# Minari dataset kind -> (the env it is of, the dataset file of a seed that it holds).
MINARI_KINDS: dict[str, tuple[str, Callable[[int], Path]]] = {
    "random-expert": ("GoToDoorRandom", train_trajectories),
    "random-prompts": ("GoToDoorRandom", lambda seed: prompt_trajectories("GoToDoorRandom", seed)),
    "new-prompts": ("GoToDoorNew", lambda seed: prompt_trajectories("GoToDoorNew", seed)),
}


def minari_id(kind: str, seed: int) -> str:
    """``dtla/gotodoor-random-expert-seed0-v0``: Minari's ``namespace/name-vN``, the replicate in the name."""
    if kind not in MINARI_KINDS:
        raise ValueError(f"unknown Minari dataset kind {kind!r}; allowed: {', '.join(MINARI_KINDS)}")
    return f"dtla/gotodoor-{kind}-seed{seed}-v0"


def minari_datasets(seeds: list[int]) -> dict[str, tuple[Path, str]]:
    """Minari dataset id -> (the trajectory file it holds, its env), for every seed's replicate."""
    return {minari_id(kind, seed): (path(seed), env) for seed in seeds for kind, (env, path) in MINARI_KINDS.items()}


# --- Distribution shift: the turned recipe and the prompts of conditions (a)-(d) ---------------
POLICY_STAGES["prompt_dtla_turned"] = ("prompt_dtla_turned", 5)
SHIFT_METRICS = Paths.metrics / "prompt_shift"
# The Prompt-DTLA stages the shift conditions score: (stage, N) of each, from params.yaml.
SHIFT_STAGES = ("prompt_dtla", "prompt_dtla_paper", "prompt_dtla_turned")


def shift_n_unlabelled(params: Params, stage: str) -> list[int]:
    """The N at which the shift conditions score ``stage``'s models (``dvc.yaml``'s matrices)."""
    if stage == "prompt_dtla":
        return params.prompt_shift.prompt_dtla_n_unlabelled
    if stage == "prompt_dtla_paper":
        return params.prompt_dtla.paper_recipe_n_unlabelled
    if stage == "prompt_dtla_turned":
        return params.prompt_dtla.turned_recipe_n_unlabelled
    if stage in READING_STAGES:
        return params.prompt_dtla_reading.n_unlabelled
    raise ValueError(f"unknown Prompt-DTLA stage {stage!r}; allowed: {', '.join(SHIFT_STAGES)}")


def shift_grid(params: Params) -> list[tuple[str, int]]:
    """(stage, N) of every Prompt-DTLA model the shift conditions score (stages ``prompt_shift*``): the
    three recipes, then the reading study's models (:func:`reading_study_stages`)."""
    return [(stage, n) for stage in (*SHIFT_STAGES, *reading_study_stages(params))
            for n in shift_n_unlabelled(params, stage)]


def shift_n_unlabelled_of(params: Params, stage: str, replicates: Replicates = BASE) -> list[int]:
    """The N at which a seed list's models of ``stage`` are scored: :func:`shift_n_unlabelled`, or for
    the claims' seeds ``claims.prompt_shift_n_unlabelled`` (our recipe only)."""
    if not replicates.name:
        return shift_n_unlabelled(params, stage)
    return params.claims.prompt_shift_n_unlabelled if stage == "prompt_dtla" else []


def shift_metrics(stage: str, n_unlabelled: int, replicates: Replicates = BASE) -> Path:
    """``reports/metrics/[claims/]prompt_shift/<stage>_n<N>.json``: one model's returns under (a)-(d),
    each seed of the list's."""
    return replicates.metrics() / SHIFT_METRICS.name / f"{policy_stage_name(stage, n_unlabelled)}.json"


# --- The reading recipe and its leave-one-out study -------------------------------------------
READING_STAGE = "prompt_dtla_reading"


def reading_stage(variant: str | None = None) -> str:
    """``prompt_dtla_reading`` (the full recipe) or ``prompt_dtla_reading_<variant>`` (one lever off,
    a name of ``config.READING_VARIANTS``): the model's files and results.csv method."""
    if variant is None:
        return READING_STAGE
    if variant not in READING_VARIANTS:
        raise ValueError(f"unknown reading variant {variant!r}; allowed: {', '.join(READING_VARIANTS)}")
    return f"{READING_STAGE}_{variant}"


# Every model the study can train (the report's table 5 rows are not among them: policy_grid has none).
READING_STAGES = tuple(reading_stage(v) for v in (None, *READING_VARIANTS))
POLICY_STAGES.update({stage: (stage, 5) for stage in READING_STAGES})


def reading_study_stages(params: Params) -> list[str]:
    """The study's models of the current DAG: the full recipe, then each variant of
    ``prompt_dtla_reading.leave_one_out``, each trained and scored (``policy_metrics``,
    ``shift_metrics``) at every N of ``prompt_dtla_reading.n_unlabelled``."""
    return [READING_STAGE] + [reading_stage(v) for v in params.prompt_dtla_reading.leave_one_out]
