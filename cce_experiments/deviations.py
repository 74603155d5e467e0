"""The results page's "Deviations from the paper": where this replication departs from the
paper, and why (markdown, one bullet per deviation)."""


# -- the page ---------------------------------------------------------------------------
DEVIATIONS = """\
- **Simulator.** PyBullet with the Clearpath Husky URDF from `pybullet_data` on procedural
  heightfields (2 m hills plus steep 1.5-2 m rocks, relief capped at 4 m), not the authors'
  Unity world; absolute numbers are not comparable, the comparison between methods is what
  is replicated. Ground friction 1.0 (Bullet's 0.5 lets the robot stall on rocks); wheel
  friction tuned so that `(v, omega)` is tracked (DESIGN.md).
- **Reward: the grid's main cells use the arrival reward.** The paper's reward, as written,
  pays more for parking at the half-way peak of `r_dist` facing the goal (~2 per step until
  T) than for arriving, since success ends the episode: scripted policies score about 211
  driving to the goal, 409 turning to face it and 778 driving half-way and stopping (even,
  20 seeds, `python examples/scripted_returns.py`). `reward="arrival"`
  (`cce/HuskyEvenArrival-v0`, `cce/HuskyUnevenArrival-v0`) keeps every per-step term and pays,
  at the step that reaches the goal, the goal's per-step reward `r_max` for the steps left to
  T (drive 1057, park 778): arriving, and arriving sooner, maximises the return. The
  paper's reward stays as a REINFORCE control (5 seeds; the `paper` cells). See
  `cce_envs.husky.HuskyNavigationEnv`.
- **Budget saved, split.** Every early end saves budget, a flip-over as much as an arrival:
  the tables give the share saved by successful episodes and by the others (flip-over,
  leaving the region) separately; they add up to the total per run.
- **Entropy sign and floor.** The paper's eq. 4 writes the Gaussian entropy with a leading
  minus; we use the differential entropy `0.5 log((2 pi e)^N det Sigma)`, so that K grows as
  the policy becomes confident, as the paper intends. REINFORCE and PPO measure it from 0
  (`--entropy-floor 0`); the entropy ratio H_c / H_0 is clipped to [0, 1], so K_c lies in
  [k0, alpha] (below).
- **Policy head.** The network outputs a per-state mean and log-std (the paper's "mean and
  covariance", l.175), the log-std bounded to [-5, 2] and starting at 0.4, where the clipped
  Gaussian's entropy peaks, so H_c cannot rise above H_0 (the paper's remedy, l.192).
- **Which entropy.** The entropy that drives K_c is that of the *clipped* Gaussian the env
  actually receives (`clip(u, -1, 1)`: atoms at the bounds plus the density inside, closed
  form), averaged over a reservoir of 256 states seen so far (probe states, measured by the
  wrapper at every episode start). The paper does not say over which states; the authors'
  code uses a grid over the state bounds or the last state. SAC reports the tanh-Gaussian
  entropy (closed-form Gaussian part plus a sampled log-Jacobian), never below the entropy at
  its log-std clamp.
- **Heading observation.** The paper's `zeta_goal` is unsigned in [0, pi]; a memoryless
  policy cannot tell left from right with it, so we use the signed heading error in
  [-pi, pi].
- **REINFORCE estimator.** Discounted reward-to-go with a critic that bootstraps where K_c
  cuts a trajectory or T truncates it, not the paper's eq. 2 (average-reward, immediate
  reward only), which cannot credit a goal-only reward such as the arrival bonus, and at lr
  1e-4 moved K_c by < 10 steps in 150 episodes where reward-to-go moved it by 40-100.
- **No update on no signal.** While every reward a run has seen is one value (before the
  first success of a sparse task), REINFORCE and PPO skip the policy step and SAC takes no
  gradient step: every episode end is a boundary, and updates on signal-free trajectories
  collapsed the entropy before the goal was found. Advantages are scaled by a running std of
  the informative ones, never normalised per trajectory. (REINFORCE's defaults have since
  become unscaled advantages inside a KL trust region, `--norm-adv none --max-kl 0.01`; the
  grid's REINFORCE cells keep the update they began with, `--norm-adv running --max-kl 0`.)
- **PPO.** The rollout is exactly the trajectory between two boundaries ("PPO adaptively
  changes the size of its buffer"); minibatches of 64, so the work per sample does not depend
  on K; GAE bootstraps at cuts and truncations.
- **SAC.** Standard SAC on the paper's network (white noise, the entropy bonus in the critic
  targets, batch 256, lr 3e-4), with "adaptively change the size of the replay buffer"
  implemented as a capacity of 10 x K_c transitions (resized when K_c changes); 5 seeds (its
  runs cost ~40x a REINFORCE run), the paper 8-10.
- **K_c, clipped to [k0, alpha].** eq. 5 with the entropy ratio H_c / H_0 clipped to
  [0, 1], so K_c lies in [k0, alpha] and has no k_max below alpha: once the entropy has fallen
  far enough K_c passes T = 400, and an episode is then a single trajectory (the paper reports
  K_c ending at 300 in every run, below T). The wrapper clips since the third round; before,
  the rule was eq. 5 with k_min 1, and 4 of the grid's SAC CCE runs had K_c at k0 - 1 once
  (an entropy a hair above H_0). K_c is chosen from the entropy after the last update.
- **Max-entropy coefficient.** Not given in the paper; we use 0.01.
- **Ego-graph.** Our own implementation of the classical elevation-aware planner
  (`cce_envs.ego_graph`: constant-`(v, omega)` arcs scored by elevation gradient, slope and
  progress), with privileged access to the height map; not the authors' code.
- **Test protocol.** 100 trials per run with goals exactly 10 m away; on uneven terrain every
  trial is on its own held-out terrain (seeds 10000-10999; training draws from 0-9999, one
  terrain per training run, a new start and goal every episode), and the trials of
  evaluation seeds 10000 + s, s = 0..9, use the 1000 test terrains once each, so CIs over
  seeds include the variation across terrains. Deterministic policy mean.
- **Metrics.** PL is the 3-D distance driven over successful trials; EC is the Euclidean norm
  of the chassis' height changes between consecutive 0.1 s control steps (m), averaged over
  all trials; a flip is a tilt beyond 75 deg.
- **Statistics.** The paper reports one mean per method (100 trials of one policy, it seems);
  we train 10 seeds (SAC 5, the paper's reward 5; PPO on uneven terrain 20 in the third
  round) and report the IQM over seeds with 95 % bootstrap CIs; a verdict rests on the CI of
  the IQM difference (pre-registered, docs/preregistration-round3.md), the grid's old rule
  (the two CIs do not overlap) beside it.
- **Two REINFORCEs.** "REINFORCE (paper lr 1e-4)" is the grid's: the paper's network and
  learning rate, `--norm-adv running --max-kl 0`. "REINFORCE (script defaults)" (third round)
  is `algos/reinforce.py` at its own defaults (chosen on the learning suite, never on these
  cells): trust region `--max-kl 0.01`, advantages in reward units, a critic fitted on a
  2048-sample buffer, 64-64 tanh, lr 1e-3; only k0, alpha, T and the budget are the paper's.
- **PointMaze.** Episodes are not given in the paper; the grid runs 100 on Medium and 30 on
  Large (T 2000 / 10000), REINFORCE with lr 0.01, a 256-256 policy and reward-to-go (the
  reward is 1 at the goal only), CCE k0 100, alpha 50000 / 100000, 5 seeds. Everything else
  is the script's default (these cells ran after issue 8): a state-dependent std, unscaled
  advantages in a KL trust region of 0.01, normalised observations.
- **PointMaze's alpha.** The paper's alpha fits a policy whose entropy hardly moves: K_c
  going from 100 to 280 at alpha 50000 means H_c / H_0 fell from 1 to 0.9964. Ours falls
  by a tenth or more once the first success is learned from, so K_c passes T (K_c last, in
  the schedule table) and CCE then makes one update per episode, at the episode's end.
"""
