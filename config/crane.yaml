# The crane of the paper, Sec. 5, eqs. (30)-(32). SI units throughout (REP 103).
# Every key here is required in the merged configuration; a scenario file or `--set
# section.key=value` overrides single values.

plant:
  M: 7.0          # trolley mass [kg]
  m: 1.025        # payload mass [kg]
  l: 0.75         # rope length [m]
  g: 9.8          # gravitational acceleration [m/s^2]

friction:         # eq. (4): F_r = f_r0 tanh(v / xi) + k_p v + k_r |v| v
  f_r0: 4.4       # Coulomb friction [N]
  k_p: 0.05       # viscous damping [N s/m]
  k_r: 0.45       # quadratic term [N s^2/m^2]
  xi: 0.01        # static friction velocity scale [m/s]

limits:           # eqs. (7)-(8)
  v_max: 0.4      # trolley speed [m/s]; the paper also forbids moving backwards
  a_max: 0.2      # trolley acceleration [m/s^2]
  theta_max: 0.0872664626  # swing angle, 5 deg [rad]
  # Protection: a move whose speed or swing passes trip_factor x v_max or x theta_max is
  # stopped (braked to rest within a_max). The margin keeps estimate noise from tripping it.
  trip_factor: 1.1

task:
  p_d: 0.6        # target position [m]; the move starts at rest at p = 0
  T: 7.0          # duration of the move [s]

timing:
  t_c: 0.1        # control period [s]
  t_0: 0.0005     # plant sampling period [s]; t_c must be a whole multiple of it
  # true: every command is computed one controller period ahead, from the state predicted to
  # its instant with the command already sent, and applied by the drive at that instant, so
  # that solve and transport time do not delay it. false: the paper's zero-delay setting.
  prepare_ahead: true

# The force disturbance d(t) of eq. (3), acting between window_start and window_end.
# The paper's magnitudes are only in its Fig. 3, which the text does not carry. These defaults
# are chosen so that the three disturbed cases matter: each one, played back open loop on the
# nominal move, misses the target by centimetres and leaves a visible swing, while staying far
# below what the drive could reject (the trolley alone needs 1.6 N to reach a_max).
#  - random: a 2 N uniform force held 50 ms is about half the 4.4 N Coulomb friction, the size of
#    the track and wheel irregularities a real trolley sees;
#  - impulse: 5 N for 0.1 s is a 0.5 N s push, a bump against the trolley that would change its
#    speed by 0.06 m/s, a third of the nominal peak speed;
#  - sine: 1 N at the pendulum's natural frequency sqrt(g / l) / (2 pi) = 0.575 Hz is the worst
#    periodic case, a rhythmic push on the load (wind gusts, an operator) that excites swing.
disturbance:
  kind: none            # none | random | impulse | sine
  window_start: 1.0     # [s]
  window_end: 3.0       # [s]
  random_amplitude: 2.0 # d is uniform in [-a, a] [N]
  random_hold: 0.05     # each random value is held this long [s]
  seed: 1               # random generator seed: the same seed gives the same run
  impulse_force: 5.0    # [N]
  impulse_duration: 0.1 # each impulse starts at window_start [s]
  sine_amplitude: 1.0   # [N]
  sine_frequency: 0.575 # [Hz]

# Steps of plant parameters during a run: a list of {time: s, l: m} or {time: s, m: kg}.
# The plant changes; the controllers and the drive keep the nominal values above.
changes: []

metrics:
  position_tolerance: 0.001  # |p - p_d| at T [m]
  velocity_tolerance: 0.001  # |v| at T [m/s]
  swing_tolerance: 0.001     # |theta| at T [rad]
  residual_window: 2.0       # residual swing is the mean |theta| over [T - this, T] [s]
  hold_window: 3.0           # the run goes on this long after T, holding at p_d [s]
  # A move_trolley goal succeeds when, settle_time after T (at the end of the hold if that is
  # sooner), the estimate is this close to p_d and this still: what a crane operator asks of a
  # move, looser than the paper's terminal constraints above, which a drive's own speed loop
  # (a lag the model (14) does not know) can leave short at T. terminal_met still reports them.
  goal_position_tolerance: 0.005  # |p - p_d| [m]
  goal_swing_tolerance: 0.002     # |theta| [rad]
  settle_time: 1.0                # [s] after T

sensing:
  # measured: the hoist's rope-length encoder and a load cell report the steps of `changes`
  # as they happen, and the drive and the controllers use the new values (the paper's MPC
  # "adapts" to them, Sec. 5.3). unknown: both keep the nominal values of `plant`.
  parameter_changes: measured
  # ideal: the controller is given the true state every period, as in the paper (./crane
  # reproduce runs so). Otherwise it is given the estimator's state, from these sensors:
  ideal: false
  period: 0.005              # sensor sample period [s]; divides t_c and every controller's
  delay: 0.0                 # from acquisition to delivery [s], whole sensor periods
  encoder_resolution: 1.0e-4 # trolley encoder step [m] (0.1 mm)
  swing_noise: 2.0e-4        # standard deviation of the swing-angle sensor [rad]
  dropout: 0.0               # probability that a sample is lost
  outage_start: 0.0          # a burst of lost samples: every one in [start, start +
  outage_duration: 0.0       # duration) of plant time [s]; duration 0: none
  seed: 7                    # noise and dropout generator seed

estimator:
  accel_noise: 0.02          # std of the unmodelled trolley acceleration [m/s^2]
  initial_std: 1.0e-3        # std of each state at the start, the crane at rest [SI]

# The MPC of Sec. 4 (and the open-loop plan, which is the same problem solved once).
mpc:
  alpha: 0.01                # J = alpha E + (1 - alpha) max |theta|, eq. (27)
  # The QP solver: osqp (ADMM on the sparse QP) or daqp (dual active set on the QP condensed
  # once per plant, crane_core/qp_condensed.py). daqp, because it is faster and its worst
  # periods are short: ./crane bench per period, median / p99 / max ms on this 2-core machine,
  # true state: osqp 0.60 / 22 / 29, daqp 0.26 / 0.74 / 1.0; with sensors: osqp 1.38 / 28 /
  # 29, daqp 0.29 / 0.78 / 1.0. DAQP, exact, softens a few end-game periods by at most a
  # tenth of a tolerance (the terminal constraints are still met; README, the bench).
  solver: daqp
  # Penalty on changes of the acceleration between moves, sum (a(i) - a(i-1))^2, relative to
  # the scale of J at the move's alpha (crane_core/mpc_qp.py, smoothing_weight) [-]. The
  # optimum of (27) alone chatters between moves that cost the same; this makes the commands
  # ones a drive can follow. ./crane reproduce prints J and the move changes with and without
  # it at alpha = 0, 0.01 and 1.
  smoothing_weight: 3.0e-4
  # Exact (l1) penalties that replace the hard constraints only when the remaining moves
  # cannot meet them: per m, m/s or rad of terminal miss, and of speed or swing overrun.
  terminal_penalty: 100.0
  constraint_penalty: 100.0
  tolerance: 1.0e-5          # OSQP absolute and relative tolerance (rows in tolerance units)
  max_iterations: 4000       # OSQP iterations per solve
  # The bound on a period's work after the start: the solver's iterations over all its
  # solves (hard try and soft), not wall time, so that runs stay reproducible. A period that
  # reaches it applies the previous plan's move and is counted (./crane bench counts those
  # periods and what they cost in J; DAQP takes at most 162 a period, OSQP 2225).
  period_iterations: 2500
  plan_iterations: 30        # convexification rounds at the start of a move
  plan_tolerance: 1.0e-6     # they stop when no planned speed moves by more [m/s]

# The baseline controllers of `--controller e2|tke|eem|lqr|zv|zvd`. Each runs at its own period
# [s], a whole multiple of timing.t_0; feedback laws run faster than the MPC's 10 Hz.
baselines:
  # Energy-based force laws of Sec. 5.4, eqs. (33)-(35), with friction compensation
  # (crane_core/energy_laws.py). Sun & Fang 2012 (the paper's [21]), whose settings the paper
  # says it follows, could not be found; these gains come from `./crane tune`
  # (crane_core/gain_tuning.py: the fastest arrival on the nominal task with the swing within
  # half of limits.theta_max, the true state fed back as in the paper), run on this
  # configuration; `./crane tune` prints them again.
  energy_period: 0.005    # 200 Hz
  e2_kp: 0.6034           # (33) [N/m]
  e2_kd: 1.5              # (33) [N s/m]
  e2_ke: 1.0              # (33) [1/(kg J)]
  e2_kv: 1.0              # (33) [kg], fixed: (33) is unchanged when all four gains scale
  tke_kp: 7.105           # (34) [N/m]
  tke_kd: 27.75           # (34) [N s/m]
  tke_ke: 1.0             # (34) [-], fixed: (34) is unchanged when all four gains scale
  tke_kv: 3.303           # (34) [-]
  eem_kp: 4.886           # (35) [N/m]
  eem_kd: 11.41           # (35) [N s/m]
  eem_ka: 0.4549          # (35) [m]
  # Discrete LQR with an integral state on the linear model (9) (crane_core/lqr.py). Weights
  # by Bryson's rule, 1 / (acceptable size)^2, the sizes taken from the task and the limits:
  # p_d / 2 = 0.3 m of position error, v_max, theta_max, w_n theta_max = 0.315 rad/s of swing
  # rate, 0.5 m s of integral error; on the input, a_max.
  lqr_period: 0.02        # 50 Hz
  lqr_position_weight: 11.11     # 1 / 0.3^2 [1/m^2]
  lqr_speed_weight: 6.25         # 1 / v_max^2 [s^2/m^2]
  lqr_swing_weight: 131.31       # 1 / theta_max^2 [1/rad^2]
  lqr_swing_rate_weight: 10.05   # 1 / (w_n theta_max)^2 [s^2/rad^2]
  lqr_integral_weight: 4.0       # 1 / 0.5^2 [1/(m s)^2]
  lqr_input_weight: 25.0         # 1 / a_max^2 [s^4/m^2]
  lqr_integral_zone: 0.02        # the integral runs only within this of p_d [m]
  # ZV / ZVD-shaped trapezoidal move (crane_core/input_shaping.py).
  shaping_period: 0.01           # 100 Hz
  shaping_accel: 0.2             # trapezoid's acceleration [m/s^2]; above a_max, a_max
  shaping_feedback_bandwidth: 2.0  # position feedback, critically damped PD [rad/s]
