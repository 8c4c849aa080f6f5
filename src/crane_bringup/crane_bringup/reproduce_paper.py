"""The numbers the paper reports (Sec. 5, Tables 1-3): ``./crane reproduce`` sets ours beside."""

PAPER_SENSING = 'sensing.ideal=true'   # the paper gives its controllers the true state

# What the paper reports (Sec. 5.1-5.3, Tables 1 and 2), by (controller, alpha, scenario).
PAPER = {
    ('mpc', 1.0, 'nominal'): {'energy_J': 2.6378},
    ('open_loop', 1.0, 'nominal'): {'energy_J': 2.6381},
    ('mpc', 1.0, 'random'): {'energy_J': 2.6593},
    ('open_loop', 1.0, 'random'): {'energy_J': 5.8463},
    ('mpc', 1.0, 'impulse'): {'energy_J': 2.6584},
    ('open_loop', 1.0, 'impulse'): {'energy_J': 2.8834},
    ('mpc', 1.0, 'sine'): {'energy_J': 2.7394},
    ('open_loop', 1.0, 'sine'): {'energy_J': 3.4252},
    ('mpc', 0.0, 'nominal'): {'max_swing_rad': 0.0062, 'residual_swing_rad': 0.0057},
    ('open_loop', 0.0, 'nominal'): {'max_swing_rad': 0.0062, 'residual_swing_rad': 0.0062},
    ('mpc', 0.0, 'random'): {'max_swing_rad': 0.0097, 'residual_swing_rad': 0.0056},
    ('open_loop', 0.0, 'random'): {'max_swing_rad': 0.0203, 'residual_swing_rad': 0.0084},
    ('mpc', 0.0, 'impulse'): {'max_swing_rad': 0.0141, 'residual_swing_rad': 0.0068},
    ('open_loop', 0.0, 'impulse'): {'max_swing_rad': 0.0413, 'residual_swing_rad': 0.0238},
    ('mpc', 0.0, 'sine'): {'max_swing_rad': 0.0513, 'residual_swing_rad': 0.0148},
    ('open_loop', 0.0, 'sine'): {'max_swing_rad': 0.0610, 'residual_swing_rad': 0.0245},
    ('mpc', 0.01, 'nominal'): {'objective': 0.0324, 'energy_J': 2.6412, 'max_swing_rad': 0.0060},
    ('open_loop', 0.01, 'nominal'): {'objective': 0.0326, 'energy_J': 2.6437,
                                     'max_swing_rad': 0.0063},
    ('mpc', 0.01, 'random'): {'objective': 0.0364, 'energy_J': 2.6839, 'max_swing_rad': 0.0096,
                              'residual_swing_rad': 0.0057},
    ('open_loop', 0.01, 'random'): {'objective': 0.0787, 'energy_J': 5.8530,
                                    'max_swing_rad': 0.0204, 'residual_swing_rad': 0.0085},
    ('mpc', 0.01, 'impulse'): {'objective': 0.0400, 'energy_J': 2.6818,
                               'max_swing_rad': 0.0133, 'residual_swing_rad': 0.0068},
    ('open_loop', 0.01, 'impulse'): {'objective': 0.0698, 'energy_J': 2.8920,
                                     'max_swing_rad': 0.0413, 'residual_swing_rad': 0.0238},
    ('mpc', 0.01, 'sine'): {'objective': 0.0793, 'energy_J': 2.8483, 'max_swing_rad': 0.0513,
                            'residual_swing_rad': 0.0148},
    ('open_loop', 0.01, 'sine'): {'objective': 0.0946, 'energy_J': 3.4267,
                                  'max_swing_rad': 0.0610, 'residual_swing_rad': 0.0245},
    ('mpc', 0.01, 'rope_change'): {'energy_J': 2.6488, 'max_swing_rad': 0.0060},
    ('mpc', 0.01, 'mass_change'): {'energy_J': 2.6494, 'max_swing_rad': 0.0060},
}

# Table 3 of the paper (Sec. 5.4): p_f [m], theta_s and theta_res [deg], t_s [s], F_a max [N].
TABLE3 = {
    'e2': (0.601, 4.86, 1.59, 14.10, 23.10),
    'tke': (0.597, 3.70, 1.40, 11.68, 14.67),
    'eem': (0.599, 3.19, 0.25, 4.18, 11.32),
    'mpc': (0.6, 0.344, 0.0, 7.0, 1.363),
}
