"""The paper's own numbers (its Tables 1, 3, 4 and 5), the one copy the tables and Figure 2 read."""

# Paper Table 1: action decoding accuracy, mean +- standard error over three seeds.
PAPER_TABLE1 = {
    10: {"vpt_idm": (0.81, 0.01), "lam_decoder": (0.97, 0.01)},
    15: {"vpt_idm": (0.82, 0.01), "lam_decoder": (0.97, 0.01)},
    20: {"vpt_idm": (0.84, 0.01), "lam_decoder": (0.98, 0.01)},
    50: {"vpt_idm": (0.91, 0.02), "lam_decoder": (0.99, 0.01)},
    75: {"vpt_idm": (0.95, 0.02), "lam_decoder": (1.00, 0.00)},
}


# Paper Tables 3 and 4: best-checkpoint return on GoToDoorRandom, mean +- standard error over
# three seeds, keyed by (labelled trajectories L, unlabelled trajectories N).
PAPER_TABLE3 = {  # VPT-BC
    (10, 50): (0.24, 0.02), (10, 100): (0.32, 0.03), (10, 500): (0.46, 0.01), (10, 1000): (0.53, 0.02),
    (20, 50): (0.26, 0.02), (20, 100): (0.32, 0.01), (20, 500): (0.41, 0.02), (20, 1000): (0.44, 0.01),
}
PAPER_TABLE4 = {  # Latent Action Policy
    (10, 50): (0.25, 0.04), (10, 100): (0.34, 0.02), (10, 500): (0.56, 0.01), (10, 1000): (0.63, 0.02),
    (20, 50): (0.26, 0.03), (20, 100): (0.36, 0.04), (20, 500): (0.50, 0.01), (20, 1000): (0.59, 0.02),
}
# Paper Table 5 (L = 20): N -> method -> (GoToDoorRandom, GoToDoorNew), best-checkpoint return
# (its caption says standard error over three seeds; A.2's text says standard deviation).
PAPER_TABLE5 = {
    50: {"bc": ((0.31, 0.01), (0.17, 0.02)), "vpt_bc": ((0.26, 0.02), (0.14, 0.02)),
         "la_policy": ((0.26, 0.03), (0.09, 0.03)), "prompt_dtla": ((0.33, 0.01), (0.23, 0.04))},
    100: {"bc": ((0.39, 0.02), (0.22, 0.04)), "vpt_bc": ((0.32, 0.01), (0.23, 0.02)),
          "la_policy": ((0.33, 0.02), (0.13, 0.00)), "prompt_dtla": ((0.38, 0.05), (0.22, 0.03))},
    500: {"bc": ((0.56, 0.02), (0.27, 0.03)), "vpt_bc": ((0.41, 0.02), (0.21, 0.03)),
          "la_policy": ((0.52, 0.03), (0.17, 0.02)), "prompt_dtla": ((0.55, 0.02), (0.34, 0.05))},
    1000: {"bc": ((0.64, 0.01), (0.24, 0.05)), "vpt_bc": ((0.44, 0.01), (0.28, 0.03)),
           "la_policy": ((0.59, 0.01), (0.22, 0.04)), "prompt_dtla": ((0.61, 0.01), (0.40, 0.03))},
}
