# QR-SAC at the paper's sizes (docs/paper.md §5): for a GPU machine.
name: qr_sac_paper
hidden: [2048, 2048, 2048, 2048]
n_quantiles: 32
n_critics: 2
policy_dropout: 0.1
policy_lr: 2.5e-5
critic_lr: 5.0e-5
gamma: 0.9896
n_step: 7
tau: 0.005
reward_scale: 1.0
alpha: 0.01
auto_alpha: false
target_entropy: null
alpha_lr: 3.0e-4
critic_clip_norm: 10.0
huber_kappa: 1.0
critic_layer_norm: false   # LayerNorm in the critic MLPs (BRO / SimBa)
policy_ema_tau: 0.0        # the acting policy: an EMA of the trained one (0: the policy itself)
bc_weight: 0.0             # the paper learns without demonstrations
teacher_weight: 0.0        # imitation of the teacher's labels on the students' own states (0: off, no labels)
teacher_q_filter: true     # ... only where Q(s, a_teacher) > Q(s, a_policy) ...
teacher_q_filter_from: 0   # ... from this update on
teacher_only_updates: 0    # an imitation-only start: the policy learns the labels alone for this many updates
teacher_decay_updates: 0   # ... its weight decaying linearly over this many updates (0: constant) ...
teacher_floor: 0.0         # ... to this share of teacher_weight
teacher_role: loss         # loss: the imitation terms above; proposal: the teacher proposes an action, the critics choose; residual: a bounded residual on the teacher (docs/learning.md, issue 50)
proposal_quantiles: 1.0    # a candidate's pessimistic value: the mean of each critic's lowest share of quantiles, the least over the critics
proposal_temperature: 0.0  # 0: the hard choice; > 0: softmax over the candidates in training, T = this x the mean |Q gap|
proposal_paces: [1.0]      # the teacher's candidates, as factors of its pace ([1.0, 1.03]: the AI 3 % faster too)
proposal_margin: 0.0       # a teacher candidate wins ties by this much (scaled reward units)
proposal_actor: true       # the policy's action a candidate (false: the critics choose among the teacher's paces alone)
proposal_target: true      # the critics' target bootstraps from the better of the policy's and the teacher's action at s'
backup_entropy: true       # the entropy bonus in the backup where the policy's action is bootstrapped from
residual_scale: 0.15       # teacher_role: residual: the executed action is clip(teacher + this x tanh(u))
residual_init_std: 0.5     # ... u's standard deviation at the start (its last layer's mean starts at 0)
residual_critic_only_updates: 0 # ... updates of the critics alone before the residual learns
proposal_imitation: false  # with teacher_role: proposal, keep the imitation terms in the actor's loss too
batch_size: 1024
precision: auto           # bf16 matmuls where the CPU has AMX, else fp32 (fp32 | bf16 force one)
threads: 0
seed: ${seed}             # follows the run seed (sophy train seed=K)
