# The Mixamo retargeting benchmark, version 1 (issue 3; spec Decisions 5 and 12).
#
# Fixed and versioned: change nothing here without bumping `version` and renaming the file,
# since reported numbers name it. Paths are relative to the shared data folder (`../shared/data`
# from the project root, or `star evaluate --data DIR`).
#
# Characters. SC = STaR's seven training characters. UC follows the issue's list (Castle_Guard,
# Man, Ortiz, XBot) where it disagrees with Decision 12, plus Sporty_Granny, which both lists
# allow (Decision 12 names it unseen, and it is the only unseen character besides Ortiz with
# Mixamo ground truth: the R2ET demo clips). Mutant (Decision 12 only) is not used: the issue's
# list wins. XBot has no GT and a partial mesh: it counts in Curv only (excluded from Pen).
#
# Motions. SAN: the 106 names of `test_list.txt` (the issue says 107; the file holds 106, and
# SAN's folders hold 107 clips because of the extra "Catwalk Walk", which is not in the list and
# is not used). R2ET demo: the 13 clip names found on Mousey, Ortiz and Sporty_Granny. Each set
# is sorted (Python string order); every 5th name (indices 4, 9, ...) is an unseen motion (UM),
# the rest seen (SM) (Decision 12). The UM names are listed below and checked against the rule.
#
# Pairs. A pair is (source rig, clip name, target character). Ground truth exists where Mixamo's
# own export of the clip onto the target exists with the same frame count: SAN raw rigs Aj, BigVegas,
# Kaya and R2ET demo Mousey, Ortiz, Sporty_Granny. SAN `_m` rigs are motion sources only, never
# GT (Decision 6). A pair needs a clip of at least `window_frames` frames at `fps`; a source rig is
# never retargeted onto its own character (Aj -> AJ, Mousey_m -> Mousey, Goblin_m -> Goblin).
# Each subset lists groups of candidate pairs (Decision 12's table). Per subset, seeded with
# (seed, subset index), up to `pairs_per_subset` pairs are drawn uniformly without replacement from
# the candidates that have GT, and the rest of the budget from those without GT (Pen and Curv
# only), so the GT rows of a subset are never crowded out by the many GT-less candidates.
# On the shared data this gives 100 pairs per subset (measured): SC+SM 100 GT pairs, 282 windows;
# UC+SM 16 GT + 84, 394 windows; SC+UM 100 GT, 298 windows; UC+UM 2 GT + 98, 345 windows.
name: mixamo_v1
version: 1
seed: 0
fps: 60
window_frames: 120
pairs_per_subset: 100
characters_dir: mixamo/characters  # NAME.npz
seen_characters: [AJ, Big_Vegas, Goblin_D_Shareyko, Kaya, Mousey, Peasant_Man, Warrok_W_Kurniawan]
unseen_characters: [Castle_Guard, Man, Ortiz, XBot, Sporty_Granny]
exclude_from_pen: [XBot]  # partial mesh (spec 0.1)

motion_sets:
  san:
    dir: mixamo/motions/san  # RIG/NAME.bvh.gz
    names_file: mixamo/motions/san/test_list.txt  # NAME.bvh per line
    rigs:  # rig folder -> its character (mesh, for the source shape), and whether it is GT
      Aj: {character: AJ, ground_truth: true}
      BigVegas: {character: Big_Vegas, ground_truth: true}
      Kaya: {character: Kaya, ground_truth: true}
      Goblin_m: {character: Goblin_D_Shareyko, ground_truth: false}
      Mousey_m: {character: Mousey, ground_truth: false}
      Mremireh_m: {character: null, ground_truth: false}  # no mesh: zero source shape (Decision 6)
      Vampire_m: {character: null, ground_truth: false}
    unseen_motions: [
      Catwalk Idle To Walk Forward, Cross Jumps Rotation, Drunk Idle, Fist Pump, Golf Post Shot,
      Hit Reaction (1), Injured Walk Left Turn, Kick Up Soccerball, Male Sitting Pose,
      Medium Hit To Head, Pistol Walk Backward Arc, Quick Steps, Run Arc Left, Sitting Yell,
      Standing Aim Overdraw, Standing Idle 04, Standing React Death Forward, Standing To Crouched,
      Standing Torch Turn Left 90, Taking A Pill, Wheelbarrow Walk Turn]
  r2et_demo:
    dir: mixamo/motions/r2et_demo
    names: [
      Angry, Gangnam Style, Hip Hop Dancing, Hip Hop Dancing2, House Dancing, Macarena Dance,
      Removing Driver, Robot Hip Hop Dance, Salsa Dancing, Situp To Idle, Swing Dancing, Thankful,
      Wave Hip Hop Dance]
    rigs:
      Mousey: {character: Mousey, ground_truth: true}
      Ortiz: {character: Ortiz, ground_truth: true}
      Sporty_Granny: {character: Sporty_Granny, ground_truth: true}
    unseen_motions: [House Dancing, Situp To Idle]

# Decision 12's table. `sources`: rigs of the motion set (default: all of them); `split`: SM or UM;
# `ground_truth`: true = the target's own clip is required, false = the target has none.
# UC+UM: Decision 12 asks for unseen -> unseen sources, but only Ortiz and Sporty_Granny are
# unseen characters with clips (2 GT pairs, House Dancing); like UC+SM's "any SM clip", any UM
# clip drives the GT-less unseen targets. SC+UM's demo group (Ortiz/Sporty_Granny -> Mousey) is
# kept for fidelity, though no clip qualifies (House Dancing has 1282 vs 1571 frames).
subsets:
  SC+SM:
    - {motions: san, split: SM, targets: [AJ, Big_Vegas, Kaya], ground_truth: true}
  UC+SM:
    - {motions: r2et_demo, split: SM, sources: [Mousey], targets: [Ortiz, Sporty_Granny], ground_truth: true}
    - {motions: san, split: SM, targets: [Castle_Guard, Man, XBot], ground_truth: false}
    - {motions: r2et_demo, split: SM, sources: [Mousey], targets: [Castle_Guard, Man, XBot], ground_truth: false}
  SC+UM:
    - {motions: san, split: UM, targets: [AJ, Big_Vegas, Kaya], ground_truth: true}
    - {motions: r2et_demo, split: UM, sources: [Ortiz, Sporty_Granny], targets: [Mousey], ground_truth: true}
  UC+UM:
    - {motions: r2et_demo, split: UM, sources: [Ortiz, Sporty_Granny], targets: [Ortiz, Sporty_Granny], ground_truth: true}
    - {motions: san, split: UM, targets: [Castle_Guard, Man, XBot], ground_truth: false}
    - {motions: r2et_demo, split: UM, targets: [Castle_Guard, Man, XBot], ground_truth: false}
