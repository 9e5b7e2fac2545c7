# Decision 7 `code` preset: the released STaR code's loss weights (default).
lambda_rec: 0.0          # no separate L_rec: the 50 % B = A pairs make L_con a reconstruction loss
lambda_con: 0.01         # L_con, positions (cm²) + raw quaternions
lambda_lp: 40.0          # Decision 4: [C]'s 10.0 on a sum of 4 per-limb means = 40.0 on our Eq. 7 mean
lambda_tc: 1.0           # Decision 11: divided by the window T (the code's hard-coded 60)
lambda_t: 0.0            # plain smoothness L_t: ablation only
lambda_j: 1.0            # joint orientation L_j (Decision 8)
lambda_twist: 10.0       # twist constraint, alpha below (Decision 8; not in the paper)
lambda_sdf: 0.0          # R2ET L_sdf baseline (Decision 10): ablation only
twist_limit_deg: 100.0
attention_weight: 2.0    # joints 7, 8, 11, 12, 15, 16, 19, 20 weigh x2
num_limb_vertices: 300   # N_l per limb, drawn with replacement once per character
num_reference_vertices: 4000
sdf_with_limb: false
sdf_thresholds: true
