# ./crane sweep config/sweeps/thousand.yaml: 1008 batch moves (a few minutes on 2 cores).
# The MPC at four alphas and three baselines, on the random-disturbance scenario, over three
# payloads and three rope lengths, each with 16 disturbance draws (the same 16 for every
# controller and crane, so that they are compared on the same pushes).
controllers: [mpc, lqr, zvd, eem]
alphas: [0.0, 0.01, 0.1, 1.0]
scenarios: [random]
set: [sensing.ideal=true]      # the paper's setting: the controllers see the true state
grid:
  plant.m: [0.8, 1.025, 1.25]  # payload [kg]
  plant.l: [0.6, 0.75, 0.9]    # rope length [m]
random:
  samples: 16
  seed: 2026
  values:
    disturbance.seed: {integers: [0, 1000000]}
