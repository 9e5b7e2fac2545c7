# Decision 7 `paper` preset: the lambdas printed in the paper, on the code's normalisations.
lambda_rec: 0.1          # L_rec on the B = A half of a batch
lambda_con: 0.1          # L_con on the other half
lambda_lp: 5.0           # as printed, on the Eq. 7 mean (Decision 4)
lambda_tc: 1.0           # Decision 11: divided by the window T
lambda_t: 0.0
lambda_j: 1.0
lambda_twist: 0.0        # twist off (not in the paper)
lambda_sdf: 0.0
twist_limit_deg: 100.0
attention_weight: 2.0
num_limb_vertices: 400   # the paper's final N_l
num_reference_vertices: 4000
sdf_with_limb: false
sdf_thresholds: true
