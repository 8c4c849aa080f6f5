# ./crane sweep config/sweeps/example.yaml: 36 batch moves (about 10 s on 2 cores).
# Three controllers on the nominal and the random-disturbance scenario, over three payloads,
# the random disturbance drawn twice (the same draws for every controller and payload).
controllers: [mpc, lqr, zvd]
alphas: [0.01]
scenarios: [nominal, random]
set: [sensing.ideal=true]      # the paper's setting: the controllers see the true state
grid:
  plant.m: [0.8, 1.025, 1.25]  # payload [kg]
random:
  samples: 2
  seed: 7
  values:
    disturbance.seed: {integers: [0, 1000000]}
