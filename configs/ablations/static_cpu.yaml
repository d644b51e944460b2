# The paper's main ablation (Tab. 3: static classes + occlusion) at CPU size, on the synthetic world's
# `benchmark` preset (48 scenes, see cpu/data.yaml), light backbone, 3 seeds; and the paper's Fig. "ablation"
# (frames, gap, pose noise) as evaluation-time sweeps of the full method's runs.
#   bevlab ablate --grid configs/ablations/static_cpu.yaml --out runs/static_cpu --parallel 2
# (about an hour on 2 CPU cores; results and analysis: docs/reproduction.md)
# CPU stand-ins (docs/reproduction.md): the DeepLab rows use resnet18 up to layer2 (configs/model/light.yaml),
# the ResNet row a ResNet-50 up to layer2 with the same widths (cpu/resnet50.yaml); random initialisation.
title: "Main ablation (paper Tab. 3), static classes, CPU size on the synthetic benchmark world"
setup:
  - [synth, --out, synthetic-benchmark-cpu, --preset, benchmark, --scenes, 48, --image-size, 225, 400, --workers, 2, --no-progress]
  - [prepare, nuscenes, --dataroot, synthetic-benchmark-cpu, --version, v1.0-synth, --out, synthetic-benchmark-cpu-labels/v1.0-synth, --workers, 2, --no-progress]
base: [../base.yaml, ../model/light.yaml, cpu/data.yaml, cpu/train.yaml, setting/static.yaml]
seeds: [0, 1, 2]
rows:
  - {name: Img, overlays: [components/img.yaml]}
  - {name: Img (BEV-supervised), overlays: [components/img_bev_supervised.yaml]}
  - {name: BEV, overlays: [components/bev.yaml]}
  - {name: Img+Temp, overlays: [components/img_temp.yaml]}
  - {name: Img+BEV, overlays: [components/img_bev.yaml]}
  - {name: BEV+Temp, overlays: [components/bev_temp.yaml]}
  - {name: Img+BEV+Temp, overlays: [components/img_bev_temp.yaml]}
  - {name: Img+BEV+Temp (ResNet-50), overlays: [components/img_bev_temp.yaml, cpu/resnet50.yaml]}
sweeps: {file: sweeps/temporal.yaml, rows: [Img+BEV+Temp]}
table: {columns: [Image, BEV, Temp, BEV loss, Backbone]}
