# The paper's Fig. "ablation" at the paper's size on real nuScenes: the full method (configs/paper_static.yaml,
# trained with N = 4) evaluated with N = 1..5 frames, frame gaps 1..4 and pose noise; nothing is retrained per
# point. configs/ablations/static.yaml has the same sweeps on its full-method row.
#   bevlab ablate --grid configs/ablations/temporal.yaml --out runs/temporal --seeds 0 1 2 --overlay my_nuscenes.yaml
title: "Frames, gap and pose noise (paper Fig. ablation), static classes, nuScenes"
base: [../paper_static.yaml, setting/static.yaml]
seeds: [0]
rows:
  - {name: Img+BEV+Temp, overlays: [components/img_bev_temp.yaml]}
sweeps: sweeps/temporal.yaml
table: {columns: [Image, BEV, Temp, Backbone]}
