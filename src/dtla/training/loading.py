"""How a trained LAM, decoder, IDM or policy is loaded: the one place that the stages, the API
(:mod:`dtla.api`) and ``python -m dtla.play`` all load them from.

Each loader takes the seed of the replicate (and the grid point, the variant and the seed list:
``replicates``, :class:`~dtla.training.outputs.Replicates`) and reads the file that :mod:`dtla.training.outputs` names for it; a missing, truncated or stale file is the
checkpoints' one-line :class:`~dtla.data.trajectories.DataError`. Models come back in eval mode
on the CPU. A replicate's trajectory files are read by :mod:`dtla.training.outputs`
(:func:`~dtla.training.outputs.train_store` and its neighbours), its expert by
:func:`dtla.training.ppo.load_expert_policy` on :func:`~dtla.training.outputs.expert_model`:
so that a stage that loads only data or the expert depends on no model's code.
"""

from __future__ import annotations

import numpy as np
import torch

from dtla.config import IDMConfig, LAMConfig
from dtla.envs import N_ACTIONS
from dtla.models.inverse_dynamics import TransitionEncoder
from dtla.models.lam import LatentActionModel
from dtla.models.mlp import ActionDecoder
from dtla.models.policy import ObservationMLP
from dtla.models.transformer import PromptTransformer, TransformerConfig
from dtla.training import outputs as out
from dtla.training.action_models import TransitionSet
from dtla.training.checkpoints import load_checkpoint
from dtla.training.lam import encode_transitions

# Policy stages whose network is the prompted transformer (the others are observation MLPs).
TRANSFORMER_STAGES = ("prompt_dtla", "prompt_dtla_paper", "prompt_dtla_turned", *out.READING_STAGES)


def load_lam(seed: int, variant: out.Variant = out.DEFAULT, replicates: out.Replicates = out.BASE) -> LatentActionModel:
    payload = load_checkpoint(out.lam_model(seed, variant, replicates), "lam")
    model = LatentActionModel(LAMConfig.model_validate(payload["config"]))
    model.load_state_dict(payload["state_dict"])
    return model.eval()


def label(lam: LatentActionModel, transitions: TransitionSet, latent: str) -> tuple[torch.Tensor, np.ndarray]:
    """The latent of each transition (``latent``: ``continuous`` or ``quantised``) and its code index."""
    continuous, quantised, codes = encode_transitions(lam, transitions.obs, transitions.next_obs)
    return (quantised if latent == "quantised" else continuous), codes.numpy()


def load_decoder(seed: int, n_labelled: int, variant: out.Variant = out.DEFAULT,
                 replicates: out.Replicates = out.BASE) -> ActionDecoder:
    payload = load_checkpoint(out.action_model("decoder", seed, n_labelled, variant, replicates), "decoder")
    config = payload["config"]
    decoder = ActionDecoder(config["latent_dim"], config["hidden_sizes"], N_ACTIONS)
    decoder.load_state_dict(payload["state_dict"])
    return decoder.eval()


def decoder_latent(seed: int, n_labelled: int, variant: out.Variant = out.DEFAULT, replicates: out.Replicates = out.BASE) -> str:
    """The kind of latent the decoder was trained on (its checkpoint's ``decoder.latent``)."""
    return load_checkpoint(out.action_model("decoder", seed, n_labelled, variant, replicates),
                           "decoder")["config"]["latent"]


def load_idm(seed: int, n_labelled: int, variant: out.Variant = out.DEFAULT,
             replicates: out.Replicates = out.BASE) -> TransitionEncoder:
    payload = load_checkpoint(out.action_model("idm", seed, n_labelled, variant, replicates), "idm")
    config = IDMConfig.model_validate(payload["config"])
    model = TransitionEncoder(config.encoder.channels, config.encoder.kernel_sizes, config.embedding_dim,
                              config.hidden_sizes, N_ACTIONS, config.idm_input, config.invariant_idm)
    model.load_state_dict(payload["state_dict"])
    return model.eval()


def load_policy_network(stage: str, n_unlabelled: int, n_labelled: int | None, seed: int,
                        variant: out.Variant = out.DEFAULT, replicates: out.Replicates = out.BASE) -> torch.nn.Module:
    """The network of a policy stage's final checkpoint (``data/policies/<name>/seed_<s>.pt``);
    ``n_labelled`` is the L in the stage's name (None for BC and Prompt-DTLA)."""
    payload = load_checkpoint(out.policy_model(stage, n_unlabelled, n_labelled, seed, variant, replicates), stage)
    state = payload["state_dict"]
    if stage in TRANSFORMER_STAGES:
        fields = TransformerConfig.__dataclass_fields__
        model = PromptTransformer(TransformerConfig(**{k: v for k, v in payload["config"].items() if k in fields}))
    else:
        latent = stage == "la_policy"  # regresses the LAM's latent (its width: the standardiser's)
        out_features = state["latents.mean"].shape[0] if latent else N_ACTIONS
        model = ObservationMLP(payload["config"]["hidden_sizes"], out_features, payload["config"]["dropout"], latent)
    model.load_state_dict(state)
    return model.eval()
