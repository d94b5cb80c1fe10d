"""The learner's train batch from the batched route's UAV flights, built in a few array
operations (``learner_batch="flights"``, the batched route's default).

RLlib's PPO turns the episodes an env runner returns into a train batch through its
default learner connector pipeline: ``AddOneTsToEpisodesAndTruncate`` (one phantom step
appended to every episode, for the value bootstrap), ``AddObservationsFromEpisodesToBatch``,
``AddColumnsFromEpisodesToTrainBatch``, ``BatchIndividualItems``, ``NumpyToTensor`` and
``GeneralAdvantageEstimation``. Every piece but the last walks the episodes one at a time
and reads each column through the episode's lookback-buffer API; the batched route hands
it one episode per UAV flight (about 700 per iteration of 16,384 agent-steps at the
defaults), and measured on 2026-12-24 that walk took about a fifth of an iteration
(docs/cluster.md).

:class:`FlightsToTrainBatch` is the whole pipeline in one piece for single-agent episodes
whose buffers are numpy arrays (what :class:`~agents.training.rllib_batched.BatchedEnvRunner`
returns): each column is concatenated from the episodes' arrays at once and the phantom
step of every episode is added by index arithmetic. It writes the **same batch** as
RLlib's pipeline, column by column and bit for bit (tested): for an episode of ``k``
steps, ``k + 1`` rows:

- ``obs``: the ``k + 1`` observations (the last one is the phantom row's, the bootstrap);
- ``actions`` and every extra model output (``action_logp``, ``action_dist_inputs``,
  ``weights_seq_no``): the ``k`` recorded rows, the last repeated for the phantom row;
- ``rewards``: the ``k`` rewards and 0;
- ``terminateds``: true only at row ``k - 1`` of a terminated episode; ``truncateds``:
  true only at row ``k - 1`` of an episode that did not terminate (truncated by the env,
  or a chunk cut at the end of a ``sample()`` call); the phantom row neither;
- ``loss_mask``: true on the ``k`` real rows;
- ``advantages`` and ``value_targets``: RLlib's ``compute_value_targets`` (the same
  function ``GeneralAdvantageEstimation`` calls) over the module's values of all rows,
  the advantages standardised over all rows as RLlib does.

It leaves the episodes as they are (RLlib's first piece appends the phantom step to
them in place), so the learner counts ``k`` env steps an episode, not ``k + 1``.

**Without the phantom rows** (``bootstrap_rows=False``, ``uav-tw train --engine rllib
--bootstrap-rows false``): the values, targets and advantages are
computed as above over all rows, then the batch keeps only the ``k`` real rows of each
episode, with no ``loss_mask`` (every row counts), and the advantages are standardised
over those rows only. RLlib's phantom rows are masked out of the loss but still go
through every minibatch's forward and backward pass (one row an episode: about 5% of
the rows at the defaults, so 26 minibatches of 2,048 an iteration instead of 24), and
their advantages enter the standardisation, although a phantom row's advantage reaches
into the next episode's first row (:func:`value_targets`). The loss of every
minibatch is then the mean over 2,048 agent-steps, as SB3's. Measured on 2026-12-24 it
takes 3% off an iteration but learned worse than RLlib's batch (docs/cluster.md), so it
is not the default.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from ray.rllib.connectors.common.numpy_to_tensor import NumpyToTensor
from ray.rllib.connectors.connector_v2 import ConnectorV2
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.core.columns import Columns
from ray.rllib.evaluation.postprocessing import Postprocessing
from ray.rllib.utils.numpy import convert_to_numpy

__all__ = ["FlightsToTrainBatch", "value_targets"]


def value_targets(values: np.ndarray, rewards: np.ndarray, terminateds: np.ndarray,
                  truncateds: np.ndarray, lengths: np.ndarray, gamma: float,
                  lambda_: float) -> np.ndarray:
    """RLlib's ``compute_value_targets`` on a batch of episodes of ``lengths`` real steps
    each followed by its phantom row, with the backward GAE recursion run over all
    episodes at once instead of one row at a time: the same floating-point operations
    in the same order, so the same float32 targets (tested against RLlib's function).

    RLlib's recursion runs over the flat rows, ``A[t] = delta[t] + gamma lambda
    propagate[t] A[t+1]``, where ``propagate`` is 0 at an episode's last real step (it
    terminated or was truncated), so every episode's real rows are one recursion of
    their own; only its phantom row (``propagate`` 1) reaches into the next episode's
    first row (a value masked out of the loss, but part of the advantages' mean and
    std, which RLlib standardises over all rows).
    """
    non_terminal = 1.0 - terminateds
    propagate = non_terminal * (1.0 - truncateds)
    next_state_values = np.append(values[1:], 0.0)
    td = rewards + gamma * non_terminal * next_state_values - values  # float64
    coef = gamma * lambda_ * propagate
    ends = np.cumsum(lengths + 1)
    starts = ends - lengths - 1
    phantom = ends - 1
    # the real rows as an (episodes, longest) matrix, each row's steps left-aligned
    longest = int(lengths.max())
    col = np.arange(longest)
    inside = col[None, :] < lengths[:, None]
    flat = np.where(inside, starts[:, None] + col[None, :], 0)
    td_m, coef_m = td[flat], coef[flat]
    adv = np.zeros((len(lengths), longest))
    running = np.zeros(len(lengths))
    for j in range(longest - 1, -1, -1):  # over the longest flight's steps, not the rows
        running = np.where(inside[:, j], td_m[:, j] + coef_m[:, j] * running, 0.0)
        adv[:, j] = running
    advantages = np.zeros(len(values), dtype=np.float32)
    advantages[flat[inside]] = adv[inside]
    # the phantom rows, from the first row of the episode after each (the last: none)
    first_next = np.append(adv[1:, 0], 0.0)
    advantages[phantom] = td[phantom] + coef[phantom] * first_next
    return (advantages + values).astype(np.float32)


def _rows(buffer) -> np.ndarray:
    """The rows of an episode's ``InfiniteLookbackBuffer`` after its lookback."""
    return np.asarray(buffer.data[buffer.lookback:])


class FlightsToTrainBatch(ConnectorV2):
    """RLlib's default PPO learner pipeline for numpy-backed single-agent episodes, in one
    piece (module docstring).

    :param gamma, lambda_: the discount and the GAE lambda, as RLlib's
        ``GeneralAdvantageEstimation`` takes them.
    :param bootstrap_rows: keep RLlib's phantom row after every episode (RLlib's batch,
        bit for bit); False: only the agent-steps (module docstring).
    """

    def __init__(self, input_observation_space=None, input_action_space=None, *,
                 gamma: float, lambda_: float, bootstrap_rows: bool = True,
                 **kwargs) -> None:
        super().__init__(input_observation_space, input_action_space, **kwargs)
        self.gamma = float(gamma)
        self.lambda_ = float(lambda_)
        self.bootstrap_rows = bool(bootstrap_rows)
        self._to_tensor = NumpyToTensor(as_learner_connector=True)

    def __call__(self, *, rl_module, batch: dict[str, Any], episodes: list,
                 explore=None, shared_data: dict | None = None, **kwargs) -> Any:
        if not episodes:
            return batch
        lengths = np.array([len(e) for e in episodes], dtype=np.int64)
        if (lengths < 1).any():
            raise ValueError("FlightsToTrainBatch: an episode of no steps")
        ends = np.cumsum(lengths + 1)  # one past each episode's phantom row
        last = ends - 2  # each episode's last real row
        phantom = ends - 1
        n = int(ends[-1])
        # the index into the concatenated k-row columns of each of the n batch rows: the
        # phantom row repeats its episode's last step
        real = np.ones(n, dtype=bool)
        real[phantom] = False
        step_index = np.cumsum(real) - 1
        step_index[phantom] = step_index[last]

        def repeated(column: np.ndarray) -> np.ndarray:
            return column[step_index]

        terminated = np.array([bool(e.is_terminated) for e in episodes])
        truncated = ~terminated | np.array([bool(e.is_truncated) for e in episodes])
        out: dict[str, Any] = {Columns.LOSS_MASK: real}  # in the order RLlib's pieces add
        for column, flag in ((Columns.TERMINATEDS, terminated),
                             (Columns.TRUNCATEDS, truncated)):
            out[column] = np.zeros(n, dtype=bool)
            out[column][last] = flag
        out[Columns.OBS] = np.concatenate([_rows(e.observations) for e in episodes])
        out[Columns.ACTIONS] = repeated(np.concatenate([_rows(e.actions) for e in episodes]))
        out[Columns.REWARDS] = np.zeros(n, dtype=np.float32)
        out[Columns.REWARDS][real] = np.concatenate([_rows(e.rewards) for e in episodes])
        for column in episodes[0].extra_model_outputs:
            if column in (Columns.STATE_IN, Columns.STATE_OUT):
                continue
            out[column] = repeated(np.concatenate(
                [_rows(e.extra_model_outputs[column]) for e in episodes]))
        module_id = DEFAULT_MODULE_ID
        module = rl_module[module_id]
        if self.bootstrap_rows:
            tensors = self._to_tensor(rl_module=rl_module, batch={module_id: out},
                                      episodes=episodes)
            batch[module_id] = tensors[module_id]
            value_inputs = batch[module_id]
        else:  # the values of every row, then the batch of the real rows only
            value_inputs = self._to_tensor(rl_module=rl_module, episodes=episodes, batch={
                module_id: {Columns.OBS: out[Columns.OBS]}})[module_id]

        # GeneralAdvantageEstimation's computation over the whole batch at once
        values = convert_to_numpy(module.compute_values(value_inputs))
        targets = value_targets(values, out[Columns.REWARDS], out[Columns.TERMINATEDS],
                                out[Columns.TRUNCATEDS], lengths, self.gamma, self.lambda_)
        advantages = targets - values
        if not self.bootstrap_rows:
            del out[Columns.LOSS_MASK]
            out = {column: value[real] for column, value in out.items()}
            targets, advantages = targets[real], advantages[real]
        advantages = (advantages - advantages.mean()) / max(1e-4, advantages.std())
        gae = {Postprocessing.ADVANTAGES: advantages, Postprocessing.VALUE_TARGETS: targets}
        if not self.bootstrap_rows:
            batch[module_id] = self._to_tensor(rl_module=rl_module, episodes=episodes,
                                               batch={module_id: {**out, **gae}})[module_id]
            return batch
        gae = self._to_tensor(rl_module=rl_module, batch={module_id: gae}, episodes=episodes)
        batch[module_id].update(gae[module_id])
        if shared_data is not None:
            shared_data["_added_loss_mask_for_valid_episode_ts"] = True
        return batch
