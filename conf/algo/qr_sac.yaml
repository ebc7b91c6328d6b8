# QR-SAC, CPU default: sizes that learn in minutes on 2 cores (docs/paper.md §5 for the paper's).
# auto-alpha, N 3, LayerNorm critics and an EMA acting policy: docs/learning.md's studies picked them;
# the teacher (imitation of the built-in AI on the student's own states): docs/learning.md, issue 32.
name: qr_sac
hidden: [256, 256]
n_quantiles: 32
n_critics: 2
policy_dropout: 0.0        # the paper's 0.1 noised the imitation fit (docs/learning.md, issue 32)
policy_lr: 3.0e-4
critic_lr: 3.0e-4
gamma: 0.99
n_step: 3
tau: 0.005
reward_scale: 0.1
alpha: 0.01
auto_alpha: true           # target entropy -2; a fixed 0.01 collapsed the entropy in minutes
target_entropy: null
alpha_lr: 3.0e-4
critic_clip_norm: 10.0
huber_kappa: 1.0
critic_layer_norm: true    # LayerNorm in the critic MLPs (BRO / SimBa)
policy_ema_tau: 0.002      # the acting policy: an EMA of the trained one (0: the policy itself)
bc_weight: 0.2             # behaviour cloning on the demo rows, x mean|Q| (0: off)
bc_q_filter: true          # ... only where Q(s, a_demo) > Q(s, a_policy)
teacher_weight: 5.0        # imitation of the teacher's labels on the students' own states (0: off, no labels)
teacher_q_filter: false    # ... only where Q(s, a_teacher) > Q(s, a_policy) (young critics misjudge it) ...
teacher_q_filter_from: 0   # ... from this update on
teacher_only_updates: 2000 # an imitation-only start: the policy learns the labels alone for this many updates
teacher_decay_updates: 20000 # ... its weight decaying linearly over this many updates (0: constant; experiment=time_trial holds it) ...
teacher_floor: 0.2         # ... to this share of teacher_weight
teacher_handover_evals: 0  # the hand-over: after this many fully clean evals in a row (0: never) ...
teacher_handover_updates: 4000 # ... the imitation weight falls to teacher_handover_floor over this many updates ...
teacher_handover_floor: 0.0 # ... (a share of teacher_weight) ...
teacher_handover_filter: false # ... and the Q filter applies from then on
teacher_handover_policy_lr: null # ... and the policy learns at this rate (null: policy_lr)
teacher_handover_margin: 0.0 # ... and the imitation counts only each action's distance past this margin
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
batch_size: 256
precision: auto           # bf16 matmuls where the CPU has AMX, else fp32 (fp32 | bf16 force one)
threads: null             # the learner's torch threads; null: its CPUs in the cluster (cluster.cpus_learner on Ray), 0: torch's default
seed: ${seed}             # follows the run seed (sophy train seed=K)
