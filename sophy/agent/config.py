"""QR-SAC hyper-parameters (``conf/algo/*.yaml`` fills this; docs/paper.md §5 gives the paper's)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from sophy.core.errors import SophyInputError


@dataclass
class QRSACConfig:
    #: Hidden layer widths, shared by the policy and each critic (paper: 4 x 2048).
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    #: Quantiles per critic, M (paper: 32).
    n_quantiles: int = 32
    #: Number of quantile critics, K (paper: 2).
    n_critics: int = 2
    #: Dropout in the policy's hidden layers (paper: 0.1); the critics have none.
    policy_dropout: float = 0.1
    #: Adam learning rates (paper: 2.5e-5 policy, 5e-5 critics).
    policy_lr: float = 3e-4
    critic_lr: float = 3e-4
    #: Per-step discount gamma and the N of the N-step return (paper: 0.9896 and 7).
    gamma: float = 0.99
    n_step: int = 3
    #: Rewards are multiplied by this in the update (the CPU preset's small nets like Q near 10-100).
    reward_scale: float = 1.0
    #: Polyak factor for the target critics, applied after every update (paper: 0.005).
    tau: float = 0.005
    #: Entropy temperature (paper: fixed 0.01). With ``auto_alpha`` it is only the start value.
    alpha: float = 0.01
    auto_alpha: bool = False
    #: Target entropy for auto-alpha; ``None`` means ``-act_dim``.
    target_entropy: float | None = None
    alpha_lr: float = 3e-4
    #: Global-norm clip of the critic gradients (paper: 10); ``None`` or 0 disables it.
    critic_clip_norm: float | None = 10.0
    #: Huber threshold kappa of the quantile loss (paper: 1).
    huber_kappa: float = 1.0
    #: Polyak factor of the acting policy, an exponential moving average of the trained policy's
    #: weights updated after every step: what rollouts, evals and checkpoints drive with. Consecutive
    #: policies of a fast-learning run differ a lot; their average drives far more consistently.
    #: 0 acts with the trained policy itself (paper).
    policy_ema_tau: float = 0.0
    #: LayerNorm after every hidden layer of the critics (BRO / SimBa / RLPD; paper: none).
    critic_layer_norm: bool = False
    #: Behaviour cloning on the demonstration rows of each batch (0: off; the paper has none):
    #: the policy loss gains ``bc_weight * max(mean|Q|, 1) * mean_d ||tanh(mu(s_d)) - a_d||^2``.
    #: The ``mean|Q|`` factor (TD3+BC's normalisation) keeps the term's pull in proportion to the
    #: Q-gradient as the values grow. With ``bc_q_filter`` a demo row counts only where the
    #: critics rate its action above the policy's (Nair et al. 2018).
    bc_weight: float = 0.0
    bc_q_filter: bool = True
    #: Imitation of the teacher's labels (0: off, and rollouts record none; the paper has none):
    #: rows with a ``teacher_action`` (the built-in AI's action in that row's own state, DAgger)
    #: add ``w(u) * max(mean|Q|, 1) * mean ||tanh(mu(s)) - a_teacher||^2`` to the policy loss,
    #: where ``w(u) = teacher_weight * max(teacher_floor, 1 - u / teacher_decay_updates)`` at
    #: update ``u`` (kickstarting, Schmitt et al. 2018; no decay when ``teacher_decay_updates``
    #: is 0). With ``teacher_q_filter`` a row counts only where the critics rate the teacher's
    #: action above the policy's, so RL stays free to go past the teacher; from update
    #: ``teacher_q_filter_from`` on (young critics, trained on the student's own actions only,
    #: misjudge the teacher's: at 1-3k updates they kept a quarter of its labels).
    teacher_weight: float = 0.0
    teacher_q_filter: bool = True
    teacher_q_filter_from: int = 0
    #: An imitation-only start: for this many updates (with labels in the batch) the policy
    #: learns only ``teacher_weight * mean ||tanh(mu(s)) - a_teacher||^2`` on every labelled
    #: row, and the entropy term ``alpha * log pi``; no Q term and no filter. The critics learn
    #: from its data as usual.
    teacher_only_updates: int = 0
    teacher_decay_updates: int = 0
    teacher_floor: float = 0.0
    #: The hand-over, keyed to competence rather than to an update count (0: off). Once this
    #: many evals in a row drove every car clean, the run calls
    #: :meth:`~sophy.agent.qr_sac.QRSACLearner.start_handover` at update ``h``; from there the
    #: imitation weight falls linearly from its scheduled value at ``h`` to
    #: ``teacher_handover_floor * teacher_weight`` over ``teacher_handover_updates`` updates
    #: (0: at once), and with ``teacher_handover_filter`` the Q filter applies from ``h`` on,
    #: judged by critics that have by then seen clean driving. At a weight of 0 the update is
    #: the pure-RL one.
    teacher_handover_evals: int = 0
    teacher_handover_updates: int = 4000
    teacher_handover_floor: float = 0.0
    teacher_handover_filter: bool = False
    #: The policy's learning rate from the hand-over on (None: ``policy_lr`` throughout). Adam
    #: moves each weight by about the learning rate whatever the gradient's size, so once the
    #: imitation's large gradient is gone the critics' small one moves the policy as fast.
    teacher_handover_policy_lr: float | None = None
    #: From the hand-over on, the imitation counts only each action's distance from the label
    #: beyond this margin (``losses.bc_loss``): RL is free within the band, pulled back past it.
    teacher_handover_margin: float = 0.0
    #: The teacher's role: ``loss`` (the imitation terms above, the policy loss's) or
    #: ``proposal`` (docs/learning.md, issue 50; IBRL, Hu et al. 2024): the teacher proposes an
    #: action and the critics choose. Acting, each learning car executes the better of its
    #: policy's sampled action and the teacher's by a pessimistic value (``proposal_quantiles``);
    #: the critics' target bootstraps from the better of the target policy's action and the
    #: teacher's at the next state, by the same rule; the actor's loss is the RL loss alone
    #: (``proposal_imitation`` keeps the imitation terms too). A proposal run always has a
    #: teacher, whatever ``teacher_weight``; the driver that evals, races and is selected is the
    #: choice (:class:`sophy.scenarios.hybrid.HybridDriver`).
    #: ``residual``: the bounded residual on the teacher (ResFiT, Ankile et al. 2025): the
    #: executed action is ``clip(teacher(s) + residual_scale * tanh(u), -1, 1)``, ``u`` the
    #: policy's sample, whose last layer starts at a zero mean; the critics judge the executed
    #: action, and the actor learns from the RL loss alone through the sum.
    teacher_role: str = "loss"
    #: The pessimistic value of a candidate: per critic, the mean of its lowest
    #: ``proposal_quantiles`` share of quantiles, then the least over the critics (1.0: the
    #: critics' means, the least of them, as the policy loss takes).
    proposal_quantiles: float = 1.0
    #: 0: the hard choice (the candidate of the highest value). > 0: a soft one, candidates
    #: drawn by ``softmax(value / T)`` with ``T = proposal_temperature x`` the batch's mean
    #: absolute gap between the policy's and the teacher's values (Q here is tens, not IBRL's
    #: [0, 1]). Evals and races always take the hard choice.
    proposal_temperature: float = 0.0
    #: The teacher's candidates, as factors of its pace (1.0: the teacher itself): ``[1.0,
    #: 1.03]`` adds the AI 3 % faster, which the critics may take where it is safe.
    proposal_paces: list[float] = field(default_factory=lambda: [1.0])
    #: A teacher candidate wins ties by this much (scaled reward units): the policy's action is
    #: taken only where its value beats every teacher candidate's by more than the margin.
    proposal_margin: float = 0.0
    #: The policy's action as a candidate (False: the critics choose among the teacher's
    #: candidates alone, ``proposal_paces``; the actor still learns and evals still drive it).
    proposal_actor: bool = True
    #: The teacher's candidate in the critics' target (False: acting only, the plain SAC target).
    proposal_target: bool = True
    #: The entropy bonus ``- alpha log pi`` in the backup where the policy's action is the one
    #: bootstrapped from (False: none anywhere, a critic of the driver, not of its noise).
    backup_entropy: bool = True
    #: The residual's bound (``teacher_role: residual``): at most this far from the teacher's
    #: action, per action dimension (ResFiT: 0.1).
    residual_scale: float = 0.15
    #: The residual's exploration at the start: the standard deviation of ``u`` its zeroed last
    #: layer starts with (the log-std's bias).
    residual_init_std: float = 0.5
    #: Updates of the critics alone before the residual's policy learns (ResFiT: 10k).
    residual_critic_only_updates: int = 0
    #: With ``teacher_role: proposal``, keep the imitation terms (``teacher_weight``, its
    #: schedule and start) in the actor's loss too.
    proposal_imitation: bool = False
    #: Mini-batch size (paper: 1024).
    batch_size: int = 256
    #: The hidden layers' matmul dtype: ``auto`` (bf16 where the CPU has bf16 matrix units,
    #: AMX; else fp32), ``fp32`` or ``bf16`` (sophy/agent/precision.py). Weights, optimiser
    #: state, output layers, losses and checkpoints stay float32 in every case.
    precision: str = "auto"
    #: Torch intra-op threads for the learner; 0 keeps torch's default. None: the learner's own
    #: CPUs, which ``sophy train`` resolves from the cluster (``cli/schema.py:learner_threads``),
    #: and torch's default elsewhere (a bench, the gym loop).
    threads: int | None = None
    seed: int = 0
    #: The divergence guard: an update whose losses, gradient norms, Q or targets are
    #: non-finite or larger than this in magnitude stops the run (the last good checkpoint stays).
    divergence_bound: float = 1e6

    def __post_init__(self) -> None:
        self.hidden = [int(h) for h in self.hidden]
        self.proposal_paces = [float(p) for p in self.proposal_paces]
        checks = [
            (len(self.hidden) > 0 and all(h > 0 for h in self.hidden), "hidden must be a non-empty list of positive widths"),
            (self.n_quantiles >= 1, "n_quantiles must be >= 1"),
            (self.n_critics >= 1, "n_critics must be >= 1"),
            (0.0 <= self.policy_dropout < 1.0, "policy_dropout must be in [0, 1)"),
            (all(0 < lr <= 1 for lr in (self.policy_lr, self.critic_lr, self.alpha_lr)),
             f"learning rates must be in (0, 1], got policy_lr={self.policy_lr:g}, critic_lr={self.critic_lr:g}, alpha_lr={self.alpha_lr:g}"),
            (self.divergence_bound > 0, "divergence_bound must be > 0"),
            (0.0 < self.gamma <= 1.0, "gamma must be in (0, 1]"),
            (self.n_step >= 1, "n_step must be >= 1"),
            (0.0 < self.tau <= 1.0, "tau must be in (0, 1]"),
            (0.0 <= self.policy_ema_tau <= 1.0, "policy_ema_tau must be in [0, 1]"),
            (self.alpha >= 0.0, "alpha must be >= 0"),
            (self.bc_weight >= 0.0, "bc_weight must be >= 0"),
            (self.teacher_weight >= 0.0, "teacher_weight must be >= 0"),
            (self.teacher_decay_updates >= 0, "teacher_decay_updates must be >= 0"),
            (self.teacher_q_filter_from >= 0, "teacher_q_filter_from must be >= 0"),
            (self.teacher_only_updates >= 0, "teacher_only_updates must be >= 0"),
            (0.0 <= self.teacher_floor <= 1.0, "teacher_floor must be in [0, 1]"),
            (self.teacher_handover_evals >= 0, "teacher_handover_evals must be >= 0"),
            (self.teacher_handover_updates >= 0, "teacher_handover_updates must be >= 0"),
            (0.0 <= self.teacher_handover_floor <= 1.0, "teacher_handover_floor must be in [0, 1]"),
            (0.0 <= self.teacher_handover_margin <= 2.0, "teacher_handover_margin must be in [0, 2]"),
            (self.teacher_handover_policy_lr is None or 0 < self.teacher_handover_policy_lr <= 1,
             "teacher_handover_policy_lr must be in (0, 1] or null"),
            (self.batch_size >= 1, "batch_size must be >= 1"),
            (self.huber_kappa > 0, "huber_kappa must be > 0"),
            (self.reward_scale > 0, "reward_scale must be > 0"),
            (self.teacher_role in ("loss", "proposal", "residual"),
             f"teacher_role must be loss, proposal or residual, got {self.teacher_role!r}"),
            (0.0 < self.residual_scale <= 2.0, "residual_scale must be in (0, 2]"),
            (0.0 < self.residual_init_std <= 2.0, "residual_init_std must be in (0, 2]"),
            (self.residual_critic_only_updates >= 0, "residual_critic_only_updates must be >= 0"),
            (0.0 < self.proposal_quantiles <= 1.0, "proposal_quantiles must be in (0, 1]"),
            (self.proposal_temperature >= 0.0, "proposal_temperature must be >= 0"),
            (len(self.proposal_paces) >= 1 and all(0.5 <= p <= 1.2 for p in self.proposal_paces),
             "proposal_paces must be a non-empty list of factors in [0.5, 1.2]"),
            (self.proposal_margin >= 0.0, "proposal_margin must be >= 0"),
            (self.precision in ("auto", "fp32", "bf16"), f"precision must be auto, fp32 or bf16, got {self.precision!r}"),
        ]
        for ok, message in checks:
            if not ok:
                raise SophyInputError(f"algo: {message}")

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "QRSACConfig":
        from sophy.core.config import from_mapping

        return from_mapping(cls, {k: v for k, v in values.items() if k != "name"}, "algo")

    @classmethod
    def preset(cls, name: str, seed: int = 0) -> "QRSACConfig":
        """``conf/algo/<name>.yaml`` outside Hydra; its ``seed`` interpolates the run seed there."""
        import yaml

        from sophy.core.paths import CONF_DIR

        path = CONF_DIR / "algo" / f"{name}.yaml"
        if not path.is_file():
            raise SophyInputError(f"algo: no preset {name!r} in {path.parent}")
        return cls.from_dict({**yaml.safe_load(path.read_text()), "seed": int(seed)})

    @property
    def proposes(self) -> bool:
        """Whether the teacher proposes actions that the critics choose among (``teacher_role``)."""
        return self.teacher_role == "proposal"

    @property
    def residual(self) -> bool:
        """Whether the policy is a bounded residual on the teacher's action (``teacher_role``)."""
        return self.teacher_role == "residual"

    @property
    def has_teacher(self) -> bool:
        """Whether the run has a teacher: a proposer, a residual's base, or an imitation weight above 0."""
        return self.proposes or self.residual or self.teacher_weight > 0

    @property
    def imitates(self) -> bool:
        """Whether the actor's loss has the teacher's imitation terms (rollouts then label states)."""
        if self.residual:
            return False
        return self.teacher_weight > 0 and (not self.proposes or self.proposal_imitation)

    def teacher_weight_at(self, updates: int, handover_at: int | None = None) -> float:
        """The imitation weight at update ``updates`` (see ``teacher_weight``), after a hand-over
        started at update ``handover_at`` when one did (see ``teacher_handover_evals``)."""
        scheduled = self._scheduled_teacher_weight(updates)
        if handover_at is None or updates < handover_at:
            return scheduled
        start = self._scheduled_teacher_weight(handover_at)
        floor = self.teacher_weight * self.teacher_handover_floor
        done = 1.0 if self.teacher_handover_updates == 0 else min(1.0, (updates - handover_at) / self.teacher_handover_updates)
        return min(scheduled, start + (floor - start) * done)

    def _scheduled_teacher_weight(self, updates: int) -> float:
        if self.teacher_weight == 0.0 or self.teacher_decay_updates == 0:
            return self.teacher_weight
        return self.teacher_weight * max(self.teacher_floor, 1.0 - updates / self.teacher_decay_updates)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
