# The paper's Fig. "ablation" at CPU size on the synthetic world's `benchmark` preset: the full method (light
# backbone, trained with N = 3, see cpu/data.yaml) evaluated with N = 1..5 frames, frame gaps 1..4 and pose
# noise; nothing is retrained per point. configs/ablations/static_cpu.yaml has the same sweeps on its
# full-method row.
#   bevlab ablate --grid configs/ablations/temporal_cpu.yaml --out runs/temporal_cpu
title: "Frames, gap and pose noise (paper Fig. ablation), CPU size on the synthetic benchmark world"
setup:
  - [synth, --out, synthetic-benchmark-cpu, --preset, benchmark, --scenes, 48, --image-size, 225, 400, --workers, 2, --no-progress]
  - [prepare, nuscenes, --dataroot, synthetic-benchmark-cpu, --version, v1.0-synth, --out, synthetic-benchmark-cpu-labels/v1.0-synth, --workers, 2, --no-progress]
base: [../base.yaml, ../model/light.yaml, cpu/data.yaml, cpu/train.yaml, setting/static.yaml]
seeds: [0, 1]
rows:
  - {name: Img+BEV+Temp, overlays: [components/img_bev_temp.yaml]}
sweeps: sweeps/temporal.yaml
table: {columns: [Image, BEV, Temp, Backbone]}
