# ./crane sweep config/sweeps/example.yaml: 108 batch moves, about half a minute on 2 cores.
# The MPC and three baselines under the random disturbance, over three payloads and three
# rope lengths, with three disturbance draws (the same three for every controller and crane).
controllers: [mpc, lqr, zvd, eem]
alphas: [0.01]
scenarios: [random]
set: [sensing.ideal=true]      # the paper's setting: the controllers see the true state
grid:
  plant.m: [0.8, 1.025, 1.25]  # payload [kg]
  plant.l: [0.6, 0.75, 0.9]    # rope length [m]
random:
  samples: 3
  seed: 7
  values:
    disturbance.seed: {integers: [0, 1000000]}
